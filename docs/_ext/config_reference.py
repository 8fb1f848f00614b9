"""The ``config-reference`` directive: the configuration reference, from the pydantic schema.

It renders :func:`slipbench.config.reference.groups` as one section (title, text, table) per
config section, in docutils nodes, so no description text is parsed as markup.
"""

from __future__ import annotations

from pathlib import Path

from docutils import nodes
from sphinx.util.docutils import SphinxDirective

import slipbench
from slipbench.config.reference import groups

#: The page depends on the schema and on every module that registers a section of it.
_SOURCES = sorted(Path(slipbench.__file__).parent.rglob("*.py"))

_COLUMNS = ("key", "type", "default", "description")
_WIDTHS = (22, 20, 14, 44)


def _anchor(title: str) -> str:
    return "config-" + nodes.make_id(title or "top-level")


class ConfigReference(SphinxDirective):
    """Insert every key of :class:`slipbench.Config` (no arguments, no content)."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        for source in _SOURCES:  # an incremental build re-reads the page when one changes
            self.env.note_dependency(str(source))
        out: list[nodes.Node] = []
        for group in groups():
            section = nodes.section(ids=[_anchor(group.title)])
            if group.title:
                section += nodes.title("", "", nodes.literal(text=group.title))
            else:
                section += nodes.title(text="Top level")
            if group.doc:
                section += nodes.paragraph(text=group.doc)
            section += self._table(group.rows)
            out.append(section)
        return out

    def _table(self, rows) -> nodes.table:
        table = nodes.table(classes=["config-reference"])
        tgroup = nodes.tgroup(cols=len(_COLUMNS))
        table += tgroup
        for width in _WIDTHS:
            tgroup += nodes.colspec(colwidth=width)
        head = nodes.thead()
        head += self._row([nodes.paragraph(text=c) for c in _COLUMNS])
        tgroup += head
        body = nodes.tbody()
        for r in rows:
            body += self._row(
                [
                    nodes.paragraph("", "", nodes.literal(text=r.key)),
                    nodes.paragraph(text=r.type),
                    nodes.paragraph("", "", nodes.literal(text=r.default)),
                    nodes.paragraph(text=r.description),
                ]
            )
        tgroup += body
        return table

    @staticmethod
    def _row(cells) -> nodes.row:
        row = nodes.row()
        for cell in cells:
            entry = nodes.entry()
            entry += cell
            row += entry
        return row


def setup(app):
    app.add_directive("config-reference", ConfigReference)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
