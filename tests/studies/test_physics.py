"""The physics study's pieces: its names, designs, terrains, the agreement's arithmetic, the
refusals before any solve, and a small matrix on the kinematic and traction plants that equals
``compare`` cell for cell.  The MuJoCo cells and the agreement are in
``test_physics_agreement.py`` (second tier)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import slipbench
from slipbench.config import load_config
from slipbench.errors import UsageError
from slipbench.studies import physics
from slipbench.studies.physics import (
    PATCH_REGION,
    TERRAINS,
    Agreement,
    default_designs,
    parse_names,
    plan_study,
)

from ..conftest import PAPER_YAML, ROOT

SHORT = {"trajectory.duration": 5.0}


def test_names_are_checked_in_the_order_given_without_repeats():
    assert parse_names("ice, dry,ice", tuple(TERRAINS), "--terrains") == ("ice", "dry")
    assert parse_names(None, ("a", "b"), "--x") == ("a", "b")
    with pytest.raises(UsageError, match=r"^--terrains: unknown name 'mud'; expected some of dry"):
        parse_names("dry,mud", tuple(TERRAINS), "--terrains")
    with pytest.raises(UsageError, match="expected at least one of"):
        parse_names(" , ", tuple(TERRAINS), "--terrains")


def test_the_paper_design_is_studied_with_the_checked_range_containing_zero(paper_config):
    assert default_designs(paper_config) == ((0.1, 0.3), (0.0, 0.25))
    # a range containing 0 is studied alone
    assert default_designs(load_config(ROOT / "configs" / "mujoco.yaml")) == ((0.0, 0.25),)
    # another design excluding 0 has no checked range: its own only
    other = load_config(PAPER_YAML, {"design.R": [5.0, 5.0]})
    assert default_designs(other) == ((0.1, 0.3),)


def test_the_patch_lies_across_the_paper_path(paper_config):
    ref = slipbench.prepare(paper_config).scenario.ref_poses
    share = TERRAINS["patch"].patch_share(ref)
    assert 0.3 < share < 0.4  # 28.8 s to the end of 60 s: 35 %
    x_lo, x_hi, y_lo, y_hi = PATCH_REGION
    on = (ref[:, 1] >= y_lo) & (ref[:, 1] <= y_hi) & (ref[:, 0] >= x_lo) & (ref[:, 0] <= x_hi)
    assert np.flatnonzero(on)[0] == 288
    assert TERRAINS["dry"].patch_share(ref) == 0.0


def test_the_agreement_is_relative_for_lengths_and_absolute_for_shares():
    a = Agreement("d", "dry", "canudas", "rms_e_y", 0.0150, 0.0144)
    assert a.relative
    assert_allclose(a.difference, 0.0006 / 0.0144, rtol=1e-12)
    s = Agreement("d", "dry", "canudas", "diverged_fraction", 0.2, 0.5)
    assert not s.relative
    assert_allclose(s.difference, -0.3, rtol=1e-12)
    assert math.isnan(Agreement("d", "ice", "c", "rms_e_y", math.nan, 1.0).difference)
    assert Agreement("d", "dry", "c", "rms_e_x", 0.0, 0.0).difference == 0.0
    assert math.isnan(Agreement("d", "dry", "c", "rms_e_x", 0.1, 0.0).difference)
    # a skid speed is compared by its difference [m/s]: both creep about 0 on grip
    skid = Agreement("d", "dry", "c", "lateral_skid_max", 0.0, 0.001)
    assert not skid.relative
    assert_allclose(skid.difference, -0.001, rtol=1e-12)


def test_the_study_refuses_a_model_file_and_bad_ranges_before_any_solve(paper_config, tmp_path):
    mjcf = tmp_path / "robot.xml"
    mjcf.write_text("<mujoco/>")
    own = load_config(
        PAPER_YAML,
        {
            "simulation.plant": "mujoco",
            "simulation.mujoco": {"model": str(mjcf)},
            "robot.wheel_radius": 0.1,
        },
    )
    with pytest.raises(UsageError, match=r"^simulation.mujoco.model: the physics study"):
        plan_study(own, plants="traction")
    with pytest.raises(UsageError, match=r"^--design-slip: expected two numbers lo,hi"):
        plan_study(paper_config, plants="kinematic", designs=["0.1"])
    with pytest.raises(UsageError, match=r"^--plants: unknown name 'rigid'"):
        plan_study(paper_config, plants="rigid")
    # a range the design refuses is refused by the config, as synth would (before a solve)
    with pytest.raises(slipbench.SlipbenchError, match=r"design\.slip"):
        plan_study(paper_config, plants="kinematic", designs=["0.3,0.1"])


def test_every_cell_is_planned_before_the_first_solve(paper_config, monkeypatch):
    from slipbench.experiments import obtain as gains

    monkeypatch.setattr(gains, "solve", lambda *a, **k: pytest.fail("solved while planning"))
    plan = plan_study(
        load_config(PAPER_YAML, SHORT),
        terrains="dry,patch",
        plants="kinematic,traction",
        controllers="canudas",
    )
    where = [(s, p, None if f is None else f.name) for s, p, f, _ in plan.cells]
    assert where == [
        ((0.1, 0.3), "kinematic", None),
        ((0.1, 0.3), "traction", "dry"),
        ((0.1, 0.3), "traction", "patch"),
        ((0.0, 0.25), "kinematic", None),
        ((0.0, 0.25), "traction", "dry"),
        ((0.0, 0.25), "traction", "patch"),
    ]
    prep = plan.cells[2][3]
    assert prep.config.simulation.plant == "traction"
    assert prep.config.simulation.terrain.patches[0].friction == 0.2
    assert tuple(prep.config.design.slip) == (0.1, 0.3)
    assert plan.cells[0][3].config.simulation.terrain is None
    assert tuple(plan.cells[3][3].config.design.slip) == (0.0, 0.25)
    # the default controllers are the config's; the default terrains three, "all" every one
    every = plan_study(paper_config, plants="traction")
    assert every.controllers == tuple(paper_config.controllers.enabled())
    assert [f.name for f in every.floors] == ["dry", "wet_grass", "ice"]
    assert [f.name for f in plan_study(paper_config, terrains="all", plants="traction").floors] == [
        *TERRAINS
    ]


@pytest.fixture(scope="module")
def small_study():
    cfg = load_config(PAPER_YAML, SHORT)
    plan = plan_study(
        cfg,
        terrains="dry,ice",
        plants="kinematic,traction",
        controllers="canudas,adaptive",
        mc=slipbench.MonteCarlo(3, 0),
    )
    return plan.run()


def test_each_cell_is_the_compare_of_its_config(small_study):
    """The study's cell equals ``slipbench.compare`` of the same config, design and runs."""
    study = small_study
    zero = load_config(PAPER_YAML, {**SHORT, "design.slip": [0.0, 0.25]})
    gains = slipbench.synthesize(zero)
    for plant, terrain in (("kinematic", ""), ("traction", "ice")):
        over = {**SHORT, "design.slip": [0.0, 0.25], "simulation.plant": plant}
        if terrain:
            over["simulation.terrain"] = dict(TERRAINS[terrain].terrain)
        res = slipbench.compare(
            load_config(PAPER_YAML, over), gains, runs=3, controllers=["canudas", "adaptive"]
        )
        for row in res.metrics:
            if row.metric not in physics.STUDY_METRICS:
                continue
            got = study.value(1, plant, terrain, row.controller, row.metric)
            assert_allclose(got, row.mean, rtol=1e-12, equal_nan=True, err_msg=str(row))


def test_the_small_study_has_its_designs_cells_and_warnings(small_study):
    study = small_study
    assert [d.label for d in study.designs] == ["design.slip [0.1, 0.3]", "design.slip [0, 0.25]"]
    assert_allclose([d.mu for d in study.designs], [147.674, 119.034], atol=5e-4)
    assert study.designs[0].range_warning.startswith("design.slip [0.1, 0.3] excludes 0")
    assert study.designs[1].range_warning is None
    assert [(c.plant, c.terrain) for c in study.cells[:3]] == [
        ("kinematic", ""),
        ("traction", "dry"),
        ("traction", "ice"),
    ]
    dry = study.cell(0, "traction", "dry")
    # on grip the paper's range clips every estimate: the adaptive law is warned of
    assert dry.values["adaptive"]["slip_clip_fraction"] == 1.0
    assert any(w.startswith("adaptive: the estimate was clipped") for w in dry.warnings)
    assert dry.plant_line.startswith("plant: traction (mu 1, c_rr 0, no patches")
    # the kinematic plant measures no slip and no skid
    kin = study.cell(0, "kinematic")
    assert "lateral_skid_max" not in kin.values["canudas"]
    assert "slip_abs_p99" not in kin.values["canudas"]
    # the traction plant creeps 0 on grip and spins on ice
    assert dry.values["canudas"]["slip_abs_p99"] == 0.0
    ice = study.cell(0, "traction", "ice").values["canudas"]
    assert ice["slip_above_fraction"] > 0.1
    assert kin.plant_line == ""
    for c in study.cells:
        for name, v in c.values.items():
            if v["diverged_fraction"] < 1.0:
                assert math.isfinite(v["rms_e_y"]), (c, name)
    # no agreement without the MuJoCo plant
    assert study.agreement() == ()
    text = study.table()
    assert "| traction | ice |" in text
    assert "### design.slip [0, 0.25] (mu 119.034), 3 runs per cell" in text


def test_the_slip_statistics_pool_the_finite_samples():
    slip = np.array([[[0.0, 0.5]], [[-0.02, 0.1]], [[np.nan, np.nan]]])  # (3 samples, 1 run, 2)
    got = physics.slip_statistics(slip, hi=0.3)
    assert got["slip_above_fraction"] == 0.25  # 0.5 of 4 finite slips
    assert got["slip_braking_fraction"] == 0.25  # -0.02 < -0.01
    assert_allclose(got["slip_abs_p99"], np.percentile([0.0, 0.5, 0.02, 0.1], 99), rtol=1e-12)
    assert all(math.isnan(v) for v in physics.slip_statistics(slip[2:], 0.3).values())
