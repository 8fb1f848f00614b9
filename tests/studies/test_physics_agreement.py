"""The traction-limited kernel plant against the MuJoCo plant on the study's terrains (issue 32,
item 4): where the tyres grip or creep they agree to the tolerances stated here and in
docs/guide/physics-verdict.md; where they spin they are not expected to (second tier; skipped
without MuJoCo).

Measured with ``make physics`` (10 runs a cell, the paper's path of 60 s), over dry, damp and
wet grass (mu 1, 0.5, 0.3), both designs and the laws without the LTV laws' saturating
command steps: rms e_y within 5.0 %, rms e_x within 2.1 %, no run diverging on either plant,
the paper range's slip_outside_range_fraction within 0.01, the largest skid within 0.05 m/s.
On snow (mu 0.2, the path's turns ask up to 0.21 g) both plants spin their wheels and skid,
and their errors part by up to 2.6 times.
"""

from __future__ import annotations

import math

import pytest

import slipbench
from slipbench.config import load_config
from slipbench.studies.physics import plan_study

from ..conftest import PAPER_YAML

pytest.importorskip("mujoco")
pytestmark = pytest.mark.slow

#: Where the tyres grip or creep: the relative difference of rms e_y and of rms e_x.
RTOL = {"rms_e_y": 0.06, "rms_e_x": 0.03}
#: ... the difference of the largest sideways skid [m/s] (traction's is the larger).
SKID_ATOL = 0.06
#: ... the difference of the paper range's slip_outside_range_fraction [-].
OUTSIDE_ATOL = 0.01
GRIP = ("dry", "damp", "wet_grass")
LAWS = ("canudas", "slip_compensated", "adaptive")


@pytest.fixture(scope="module")
def study():
    plan = plan_study(
        load_config(PAPER_YAML),
        terrains=(*GRIP, "snow"),
        plants="traction,mujoco",
        controllers=LAWS,
        mc=slipbench.MonteCarlo(2, 0),
    )
    return plan.run()


def test_traction_agrees_with_mujoco_where_the_tyres_grip(study):
    checked = 0
    for a in study.agreement():
        if a.terrain not in GRIP:
            continue
        where = f"{a}: difference {a.difference:.4g}"
        if a.metric in RTOL:
            assert abs(a.difference) <= RTOL[a.metric], where
            checked += 1
        elif a.metric == "diverged_fraction":
            assert a.traction == a.mujoco == 0.0, where
        elif a.metric == "lateral_skid_max":
            assert abs(a.difference) <= SKID_ATOL, where
        elif a.metric == "slip_outside_range_fraction" and a.design == study.designs[0].label:
            assert abs(a.difference) <= OUTSIDE_ATOL, where
    assert checked == 2 * len(GRIP) * len(LAWS) * 2  # designs x terrains x laws x metrics


def test_on_grip_both_plants_clip_the_paper_range_and_rank_the_same(study):
    """The design-range finding holds on both plants: on dry concrete the paper's range clips
    every estimate and the adaptive law is the worst of the three; with [0, 0.25] it is within
    15 % of canudas (9.8 % over the verdict's 10 runs of 60 s, 10.6 % on this test's shorter
    matrix: the margin is for the run length, not the plant)."""
    for plant in ("traction", "mujoco"):
        cell = study.cell(0, plant, "dry")
        assert cell.values["adaptive"]["slip_clip_fraction"] == 1.0
        assert study.ranking(cell) == ("canudas", "slip_compensated", "adaptive")
        zero = study.cell(1, plant, "dry").values
        assert zero["adaptive"]["slip_clip_fraction"] < 0.6  # the noise below 0 only
        assert zero["adaptive"]["rms_e_y"] < 1.15 * zero["canudas"]["rms_e_y"]


def test_on_snow_both_spin_and_they_part(study):
    """Where the tyres spin both plants measure it; their errors are not held together."""
    parts = []
    for d in study.designs:
        tr = study.cell(d.label, "traction", "snow").values
        mj = study.cell(d.label, "mujoco", "snow").values
        for law in LAWS:
            for v in (tr[law], mj[law]):
                assert v["slip_above_fraction"] > 0.0, (d.label, law, v)
                assert v["lateral_skid_max"] > 0.1, (d.label, law, v)
    for a in study.agreement():
        if a.terrain == "snow" and a.metric == "rms_e_y" and math.isfinite(a.difference):
            parts.append(abs(a.difference))
    # documented, not a tolerance: canudas's error on the traction plant is 2.6 times MuJoCo's
    assert max(parts) > 1.0
