"""The controllers' curve styles: the report's table, and the fallback for a name it lacks."""

from __future__ import annotations

import subprocess
import sys

from slipbench.report.styles import FALLBACK_COLOURS, STYLES, Style, style


def test_a_named_controller_gets_its_designed_style():
    assert style("adaptive") == Style("#1f77b4", "-")
    assert style("lmi_fixed").kwargs() == {"color": "#17becf", "ls": "-."}


def test_an_unnamed_controller_gets_a_dotted_fallback_colour_none_of_the_designed_ones():
    designed = {s.color for s in STYLES.values()}
    got = {style(f"new_law_{i}") for i in range(40)}
    assert {s.linestyle for s in got} == {":"}
    assert {s.color for s in got} <= set(FALLBACK_COLOURS)
    assert not set(FALLBACK_COLOURS) & designed
    assert len({s.color for s in got}) > 1  # the name picks among them


def test_the_fallback_is_the_same_in_another_process():
    """Picked by a checksum of the name, not by ``hash()`` (salted per process)."""
    code = "from slipbench.report.styles import style; print(style('new_law').color)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == style("new_law").color
