"""How each controller's curves look in every figure: one table keyed by controller name.

A controller the table does not name (a new one, before it is given a style here) still gets
a style of its own: one of :data:`FALLBACK_COLOURS`, picked by its name (the same in every
process and run), dotted, so it stands apart from the designed ones.
"""

from __future__ import annotations

import zlib
from typing import NamedTuple

__all__ = ["FALLBACK_COLOURS", "STYLES", "Style", "style"]


class Style(NamedTuple):
    """A curve's matplotlib style: ``color`` (a hex colour) and ``linestyle``."""

    color: str
    linestyle: str = "-"

    def kwargs(self) -> dict[str, str]:
        """The keywords of ``Axes.plot``: ``{"color": ..., "ls": ...}``."""
        return {"color": self.color, "ls": self.linestyle}


#: The styles of the registered controllers (matplotlib's tab10 colours).
STYLES: dict[str, Style] = {
    "canudas": Style("#d62728"),
    "canudas_nonlinear": Style("#ff7f0e", "--"),
    "slip_compensated": Style("#2ca02c"),
    "ltv_unicycle": Style("#8c564b"),
    "ltv_slip_compensated": Style("#e377c2", "--"),
    "adaptive": Style("#1f77b4"),
    "lmi_fixed": Style("#17becf", "-."),
    "adaptive_lp": Style("#9467bd", "--"),
}

#: Colours of the controllers :data:`STYLES` does not name (none of them in :data:`STYLES`).
FALLBACK_COLOURS = ("#bcbd22", "#7f7f7f", "#393b79", "#637939", "#8c6d31", "#843c39")


def style(name: str) -> Style:
    """The style of controller ``name``: its entry of :data:`STYLES`, else a dotted line in the
    fallback colour its name picks."""
    known = STYLES.get(name)
    if known is not None:
        return known
    return Style(FALLBACK_COLOURS[zlib.crc32(name.encode()) % len(FALLBACK_COLOURS)], ":")
