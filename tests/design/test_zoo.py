"""A robot zoo through ``slipbench init``: 4 wheel bases x 5 top wheel speeds x 5 control
periods (100 robots with no preset).  Every one must certify through the public synthesis
path (``slipbench.init_config`` solves with ``slipbench.synthesize``: a fresh problem, the
settings ladder, the certificate).  Slow: 988.6 s for the 100 on 2 shared cores, about 10 s
per robot (docs/guide/robot.md has the outcome table)."""

from __future__ import annotations

import itertools
import os

import pytest

import slipbench

WHEEL_BASES = (0.1, 0.2, 0.4, 0.8)  # [m]
TOP_SPEEDS = (0.2, 0.5, 1.0, 2.0, 4.0)  # [m/s]
SAMPLE_TIMES = (0.005, 0.01, 0.02, 0.05, 0.1)  # [s]
ZOO = list(itertools.product(WHEEL_BASES, TOP_SPEEDS, SAMPLE_TIMES))
#: The zoo's corners (smallest/largest b, v^M and T_m) run in every `make test`; the other 92
#: robots run with SLIPBENCH_ZOO=1 (`make zoo`), because the whole zoo takes ~10-16 min on
#: 2 cores, three times the rest of the suite.
CORNERS = set(
    itertools.product(
        WHEEL_BASES[:: len(WHEEL_BASES) - 1],
        TOP_SPEEDS[:: len(TOP_SPEEDS) - 1],
        SAMPLE_TIMES[:: len(SAMPLE_TIMES) - 1],
    )
)
WHOLE_ZOO = os.environ.get("SLIPBENCH_ZOO") == "1"


def test_the_zoo_has_100_robots():
    assert len(set(ZOO)) == 100
    assert len(CORNERS) == 8


@pytest.mark.slow
@pytest.mark.parametrize(("b", "v", "T"), ZOO, ids=[f"b{b}-v{v}-T{T}" for b, v, T in ZOO])
def test_every_robot_of_the_zoo_certifies_through_init(b, v, T):
    if not WHOLE_ZOO and (b, v, T) not in CORNERS:
        pytest.skip("one of the zoo's 92 inner robots: run them with `make zoo`")
    res = slipbench.init_config(wheel_base=b, max_wheel_speed=v, sample_time=T, name="zoo")
    assert res.certified, res.reason
    assert res.gains.certificate.passed
    assert res.mu > 0
    assert res.rung == len(res.gains.attempts)
    assert f"# Certified when written: mu = {res.mu:.6g}" in res.text
