"""Reference trajectories and slip processes."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slipbench.closedloop import trajectories
from slipbench.config import load_config
from slipbench.design import model
from slipbench.design.spec import DesignSpec
from slipbench.errors import ConfigError
from slipbench.experiments.prepare import build_scenario

from ..conftest import PAPER_YAML

KINDS = {
    "paper": "{kind: paper}",
    "line": "{kind: line, speed: 1.0}",
    "circle": "{kind: circle, speed: 1.0, radius: 2.0}",
    "figure_eight": "{kind: figure_eight, speed: 1.0, radius: 2.0}",
    "sinusoid": "{kind: sinusoid, speed: 1.0, omega_amplitude: 0.5, period: 10.0}",
}


def scenario(*overrides):
    cfg = load_config(PAPER_YAML, list(overrides))
    return build_scenario(cfg, DesignSpec.from_config(cfg))


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_stays_in_the_design_box(kind):
    sc = scenario(f"trajectory={KINDS[kind]}")
    assert sc.ref_wheels.shape == (600, 2)
    assert np.all((sc.ref_wheels >= 0.4 - 1e-12) & (sc.ref_wheels <= 1.5 + 1e-12))


def test_paper_trajectory_and_slip_sweep_the_full_ranges():
    sc = scenario()
    assert_allclose(sc.ref_wheels.min(axis=0), 0.4, atol=2e-3)
    assert_allclose(sc.ref_wheels.max(axis=0), 1.5, atol=2e-3)
    assert_allclose(sc.slip.min(axis=0), 0.1, atol=2e-3)
    assert_allclose(sc.slip.max(axis=0), 0.3, atol=2e-3)


def test_reference_poses_are_the_zoh_integral_of_the_wheel_speeds():
    sc = scenario("trajectory={kind: sinusoid}")
    pose = np.zeros(3)
    for k in range(50):
        pose = model.zoh_step(pose, sc.ref_wheels[k], np.zeros(2), 0.5, 0.1)
        assert_allclose(sc.ref_poses[k + 1], pose, rtol=1e-12, atol=1e-12)


def test_circle_has_the_requested_radius():
    sc = scenario("trajectory={kind: circle, speed: 1.0, radius: 2.0}")
    centre = np.array([0.0, 2.0])  # left turn from the origin heading along +x
    assert_allclose(np.linalg.norm(sc.ref_poses[:, :2] - centre, axis=1), 2.0, rtol=1e-9)


def test_figure_eight_returns_to_the_start_after_two_loops():
    sc = scenario("trajectory={kind: figure_eight, speed: 1.0, radius: 1.0, duration: 30}")
    loop = 2 * np.pi  # 2 pi R / v
    k = round(2 * loop / 0.1)
    assert np.linalg.norm(sc.ref_poses[k, :2]) < 0.15
    assert sc.ref_poses[:, 1].max() > 1.5
    assert sc.ref_poses[:, 1].min() < -1.5


def test_trajectory_leaving_the_box_names_time_and_value():
    with pytest.raises(ConfigError) as info:
        scenario("trajectory={kind: circle, speed: 1.4, radius: 1.0}")
    text = str(info.value)
    assert "trajectory leaves the design box at t = 0.00 s" in text
    assert "right wheel is 1.75, outside [0.4, 1.5]" in text


def test_slip_leaving_the_box_names_time_and_value():
    with pytest.raises(ConfigError) as info:
        scenario("simulation.slip={kind: sinusoid, mean: [0.2, 0.2], amplitude: [0.15, 0.0]}")
    assert "simulation.slip leaves the design box at t = " in str(info.value)
    assert "the true slip of the right wheel" in str(info.value)


def test_random_walk_stays_in_the_box_and_starts_at_start():
    t = np.arange(1000) * 0.1
    rng = np.random.default_rng(0)
    from slipbench.closedloop.trajectories import RandomWalkSlip

    proc = RandomWalkSlip(kind="random_walk", start=(0.15, 0.25), step_std=0.5)
    kind, params = trajectories.slip_section_params(proc)
    s = trajectories.slip_profile(kind, params, t, (0.1, 0.3), rng.standard_normal((1000, 4, 2)))
    assert s.shape == (1000, 4, 2)
    assert np.all((s >= 0.1) & (s <= 0.3))
    assert_allclose(s[0], [[0.15, 0.25]] * 4)
    assert np.abs(np.diff(s, axis=0)).max() <= 0.5 * np.sqrt(0.1) * 6


def test_fold_into_is_identity_inside_and_reflects_outside():
    x = np.array([0.1, 0.2, 0.3, 0.35, 0.05, 0.55])
    assert_allclose(trajectories.fold_into(x, 0.1, 0.3), [0.1, 0.2, 0.3, 0.25, 0.15, 0.15])


def test_duration_shorter_than_a_sample_is_an_error():
    with pytest.raises(ConfigError, match="shorter than one sample"):
        trajectories.time_grid(0.01, 0.1)
