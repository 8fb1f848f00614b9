"""The gallery's examples (docs/examples/plot_*.py) use only the public API and have a title.

They are not run here: the docs build runs every one of them (sphinx-gallery, abort on error).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import slipbench
import slipbench.api

EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"
SCRIPTS = sorted(EXAMPLES.glob("plot_*.py"))
PUBLIC = frozenset(slipbench.__all__)
API = frozenset(slipbench.api.__all__)


def private_uses(source: str) -> list[str]:
    """Every use of slipbench in ``source`` that is not a public name, one line each.

    A name bound to the package (``import slipbench``, ``import slipbench as sb``) may be followed
    by a name of ``slipbench.__all__``, or by ``api`` and a name of ``slipbench.api.__all__``; a
    name bound to ``slipbench.api`` by a name of its ``__all__``.  ``from`` imports of either
    module must import such names; any other slipbench module is private.
    """
    tree = ast.parse(source)
    package, api, bad = set(), set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "slipbench":
                    package.add(alias.asname or "slipbench")
                elif alias.name == "slipbench.api":
                    (api if alias.asname else package).add(alias.asname or "slipbench")
                elif alias.name.startswith("slipbench."):
                    bad.append(f"line {node.lineno}: import {alias.name}")
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("slipbench"):
            allowed = {"slipbench": PUBLIC | {"api"}, "slipbench.api": API}.get(node.module)
            for alias in node.names:
                if allowed is None or alias.name not in allowed:
                    bad.append(f"line {node.lineno}: from {node.module} import {alias.name}")
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)):
            continue
        name, attr = node.value.id, node.attr
        of_package = name in package and attr not in PUBLIC and attr != "api"
        if of_package or (name in api and attr not in API):
            bad.append(f"line {node.lineno}: {name}.{attr}")
    for node in ast.walk(tree):  # slipbench.api.<name>
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Attribute)
            and isinstance(node.value.value, ast.Name)
            and node.value.value.id in package
            and node.value.attr == "api"
            and node.attr not in API
        ):
            bad.append(f"line {node.lineno}: {node.value.value.id}.api.{node.attr}")
    return bad


def test_there_are_examples():
    assert len(SCRIPTS) >= 5, SCRIPTS
    assert (EXAMPLES / "README.txt").read_text().strip()


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_example_uses_only_public_names(script: Path):
    source = script.read_text()
    assert private_uses(source) == []
    assert "import slipbench" in source


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_example_has_a_title(script: Path):
    doc = ast.get_docstring(ast.parse(script.read_text()), clean=False) or ""
    lines = doc.strip().splitlines()
    assert len(lines) >= 2, f"{script.name}: no docstring title"
    title, rule = lines[0].strip(), lines[1].strip()
    assert title, f"{script.name}: empty title"
    assert set(rule) == {"="}, f"{script.name}: title not underlined with '='"
    assert len(rule) >= len(title), f"{script.name}: title's underline too short"


@pytest.mark.parametrize(
    ("source", "found"),
    [
        ("import slipbench as sb\nsb.synthesize\nsb.api.BagOutput", []),
        ("import slipbench as sb\nsb.bag_target", ["line 2: sb.bag_target"]),
        ("import slipbench\nslipbench.design.law", ["line 2: slipbench.design"]),
        ("import slipbench as sb\nsb.api.Prepared", ["line 2: sb.api.Prepared"]),
        ("import slipbench.api as api\napi.tasks", ["line 2: api.tasks"]),
        ("import slipbench.api\nslipbench.api.KEEP_TRACES", []),
        ("from slipbench.api import prepare, solve", ["line 1: from slipbench.api import solve"]),
        ("from slipbench.design import law", ["line 1: from slipbench.design import law"]),
        ("import slipbench.io", ["line 1: import slipbench.io"]),
    ],
)
def test_private_uses_finds_private_names(source: str, found: list[str]):
    assert private_uses(source) == found
