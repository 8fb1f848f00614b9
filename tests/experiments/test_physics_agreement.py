"""The traction-limited kernel plant against the MuJoCo plant, on the study's terrains
(issue 32, item 4): where the tyres grip or creep they agree to the tolerance stated here and
in docs/guide/physics-verdict.md; where they spin they are not expected to (second tier;
skipped without MuJoCo).

Measured with ``make physics`` (10 runs a cell, the paper's path of 60 s) and here with 2 runs:

* dry, damp and wet grass (mu 1, 0.5, 0.3), the laws without the LTV laws' saturating command
  steps (canudas, slip_compensated, adaptive), both designs: rms e_y and rms e_x within
  :data:`RTOL` of each other, no run diverges on either plant, and the skid below 2 cm/s;
* snow (mu 0.2): the tyres spin on both (measured slips beyond the design range, sideways skids
  above 0.1 m/s), but the traction plant's error is not held to MuJoCo's: its wheels are
  massless stiff servos that spin up within a sub-step, MuJoCo's are torque-limited and spin up
  over tens of milliseconds, and a sliding MuJoCo tyre chatters (a few percent below mu N).
"""

from __future__ import annotations

import math

import pytest

import slipbench
from slipbench.config import load_config
from slipbench.experiments.physics import plan_study

from ..conftest import PAPER_YAML

pytest.importorskip("mujoco")
pytestmark = pytest.mark.slow

#: Where the tyres grip or creep, traction and MuJoCo agree on rms e_y and rms e_x within this
#: (relative; measured at most 3.6 %, docs/guide/physics-verdict.md).
RTOL = 0.05
#: ... and on the largest sideways skid [m/s] within this (absolute: both about 0).
SKID_ATOL = 0.02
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
        where = f"{a.design}, {a.terrain}, {a.controller}, {a.metric}: {a}"
        if a.metric in ("rms_e_y", "rms_e_x"):
            assert abs(a.difference) <= RTOL, where
            checked += 1
        elif a.metric == "diverged_fraction":
            assert a.traction == a.mujoco == 0.0, where
        elif a.metric == "lateral_skid_max":
            assert abs(a.difference) <= SKID_ATOL, where
    assert checked == 2 * len(GRIP) * len(LAWS) * 2  # designs x terrains x laws x metrics


def test_on_grip_both_plants_clip_the_paper_range_and_rank_the_same(study):
    """The design-range finding holds on both plants: on dry concrete the paper's range clips
    every estimate, and the adaptive law is the worst of the three there."""
    for plant in ("traction", "mujoco"):
        cell = study.cell(0, plant, "dry")
        assert cell.values["adaptive"]["slip_clip_fraction"] == 1.0
        assert study.ranking(cell)[-1] == "adaptive"
        zero = study.cell(1, plant, "dry")  # [0, 0.25]: the estimate is not clipped
        assert zero.values["adaptive"]["slip_clip_fraction"] < 0.5


def test_on_snow_both_spin_and_they_part(study):
    """Where the tyres spin both plants measure it; their errors are not held together."""
    for design in (0, 1):
        for law in LAWS:
            tr = study.cell(design, "traction", "snow").values[law]
            mj = study.cell(design, "mujoco", "snow").values[law]
            for v in (tr, mj):
                if v["diverged_fraction"] < 1.0:
                    assert v["lateral_skid_max"] > 0.1, (design, law, v)
            parts = [
                a
                for a in study.agreement()
                if a.terrain == "snow" and a.metric == "rms_e_y" and math.isfinite(a.difference)
            ]
    # documented, not a tolerance: at least one law's error differs by more than RTOL
    assert any(abs(a.difference) > RTOL for a in parts)
