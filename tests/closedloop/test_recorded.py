"""Recorded references: the CSV reader, wheel-speed resampling, and a path's derivatives."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slipbench.closedloop.recorded import parse_table, reference_from_table, span
from slipbench.design.model import wheels_from_v_omega
from slipbench.errors import ConfigError


def test_comments_blank_lines_and_extra_columns():
    text = (
        "# a header comment\n\nt,v_r_ref,v_l_ref,extra\n0,1,1,x9\n"
        if False
        else (
            "# recorded on a test day\n\nt, v_r_ref ,v_l_ref,extra  # trailing comment\n"
            "0,1.0,0.9,7\n0.5,1.1,0.9,7\n1.0,1.2,0.9,7\n1.5,1.3,0.9,7\n"
        )
    )
    table = parse_table(text, "mem.csv")
    assert list(table.columns) == ["t", "v_r_ref", "v_l_ref", "extra"]
    assert table.rows == 4
    assert table.lines.tolist() == [4, 5, 6, 7]
    assert span(table) == 1.5
    wheels = reference_from_table(table, np.array([0.0, 0.25, 1.5]), 0.5)
    assert_allclose(wheels, [[1.0, 0.9], [1.05, 0.9], [1.3, 0.9]], rtol=0, atol=1e-15)


def test_a_path_gives_the_speed_and_turn_rate_of_the_circle_it_samples():
    # a circle of radius 2 m driven at 1 m/s, sampled at 10 Hz without noise
    R, v, b = 2.0, 1.0, 0.5
    t = np.arange(0, 20.0, 0.1)
    x, y = R * np.sin(v * t / R), R - R * np.cos(v * t / R)
    text = "t,x,y\n" + "".join(
        f"{a:.2f},{p:.9f},{q:.9f}\n" for a, p, q in zip(t, x, y, strict=True)
    )
    table = parse_table(text, "circle.csv")
    inner = np.arange(2.0, 18.0, 0.1)  # away from the ends, where a spline is free
    wheels = reference_from_table(table, inner, b)
    expected = wheels_from_v_omega(np.full(inner.size, v), np.full(inner.size, v / R), b)
    assert_allclose(wheels, expected, rtol=0, atol=2e-3)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("t,x,y\n0,0,0\n1,1,0\n1,2,0\n3,3,0\n", "line 4: time 1 s is not after the previous 1 s"),
        ("t,x,y\n0,0,0\n1,1,0\n2,2,0\n", "3 data rows"),
        ("t,t,y\n0,0,0\n", "column 't' appears twice"),
        ("x,y\n0,0\n", "missing column(s) t"),
        ("t,x,y\n0,0,0\n1,inf,0\n2,2,0\n3,3,0\n", None),  # x is not required by the reader
    ],
)
def test_reader_errors_name_the_file_the_line_and_the_problem(text, needle):
    if needle is None:
        table = parse_table(text, "f.csv")
        with pytest.raises(ConfigError, match=r"f\.csv: line 3: column x: non-finite"):
            reference_from_table(table, np.array([0.0, 1.0]), 0.5)
        return
    with pytest.raises(ConfigError) as info:
        parse_table(text, "f.csv")
    assert str(info.value).startswith("f.csv: ")
    assert needle in str(info.value)
