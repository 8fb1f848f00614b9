"""The batched closed loop: exact tracking without noise, seeding, counting, divergence."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from slipbench.closedloop.controllers.adaptive import Adaptive, AdaptiveLP
from slipbench.closedloop.controllers.base import Command
from slipbench.closedloop.controllers.canudas import Canudas
from slipbench.closedloop.controllers.slip_compensated import SlipCompensated
from slipbench.closedloop.simulate import initial_pose, run_noise, simulate
from slipbench.config import load_config
from slipbench.design import model
from slipbench.design.spec import DesignSpec
from slipbench.experiments.prepare import build_scenario

from ..conftest import PAPER_YAML

QUIET = [
    "trajectory={kind: line, speed: 1.0, duration: 20}",
    "simulation.initial_error=[0, 0, 0]",
    "simulation.noise={position_std: 0, heading_std: 0, slip_std: 0}",
]


def scenario(*overrides):
    cfg = load_config(PAPER_YAML, [*QUIET, *overrides])
    return build_scenario(cfg, DesignSpec.from_config(cfg))


def controllers(result):
    b = 0.5
    return {
        "canudas": Canudas(b),
        "slip_compensated": SlipCompensated(b),
        "adaptive": Adaptive(result.gains, result.vertices, b),
        "adaptive_lp": AdaptiveLP(result.gains, result.vertices, b, sample_time=0.1),
    }


def test_slip_aware_controllers_track_a_line_exactly_under_constant_slip(paper_result):
    sc = scenario("simulation.slip={kind: constant, value: [0.25, 0.15]}")
    for name, ctrl in controllers(paper_result).items():
        tr = simulate(sc, ctrl, 2, seed=0)
        err = np.abs(tr.e_true).max()
        if name == "canudas":
            assert err > 0.05, "without slip knowledge the linear law must drift"
        else:
            assert err < 1e-9, name


def test_canudas_tracks_a_line_exactly_without_slip():
    sc = scenario("simulation.slip={kind: constant, value: [0.0, 0.0]}", "design.slip=[0.0, 0.3]")
    tr = simulate(sc, Canudas(0.5), 2, seed=0)
    assert np.abs(tr.e_true).max() < 1e-12


def test_initial_pose_has_the_requested_error():
    ref = np.array([1.0, -2.0, 0.7])
    e0 = np.array([0.2, -0.2, 0.1])
    assert_allclose(model.tracking_error(ref, initial_pose(ref, e0)), e0, atol=1e-15)


def test_run_i_does_not_depend_on_the_number_of_runs():
    a, b = run_noise(7, 3, 50), run_noise(7, 8, 50)
    assert_array_equal(a, b[:, :3])
    assert not np.array_equal(run_noise(8, 3, 50), a)


def test_noise_is_each_runs_own_stream_whatever_the_threads_or_chunk():
    # 3000 runs x 50 steps are drawn on two threads; each run must still be the counter-based
    # normals of its own index (drawn here one run at a time)
    from slipbench.closedloop.engine.noise import normals

    z = run_noise(11, 3000, 50, first=20)
    for i in (0, 1, 1499, 1500, 2999):
        assert_array_equal(z[:, i, :], normals(11, 1, 50, first=20 + i)[:, 0])
    assert_array_equal(run_noise(11, 5, 50, first=1020), z[:, 1000:1005])


def test_traces_of_shared_runs_are_identical_across_batch_sizes(paper_result):
    cfg = load_config(PAPER_YAML, ["trajectory.duration=10"])
    sc = build_scenario(cfg, DesignSpec.from_config(cfg))
    ctrl = Adaptive(paper_result.gains, paper_result.vertices, 0.5)
    small, big = simulate(sc, ctrl, 2, seed=3), simulate(sc, ctrl, 5, seed=3)
    assert_array_equal(small.e_true, big.e_true[:, :2])
    assert_array_equal(small.wheels, big.wheels[:, :2])


def test_estimates_are_clipped_into_the_box_and_counted():
    sc = scenario(
        "simulation.slip={kind: constant, value: [0.3, 0.1]}", "simulation.noise.slip_std=0.05"
    )
    tr = simulate(sc, SlipCompensated(0.5), 4, seed=0)
    assert np.all((tr.slip_est >= 0.1) & (tr.slip_est <= 0.3))
    # at the bounds, about half of the noisy estimates fall outside and are clipped
    frac = tr.slip_clipped.sum() / tr.slip_est.size
    assert 0.4 < frac < 0.6


def test_saturation_limits_the_applied_speeds():
    sc = scenario("simulation.initial_error=[0.9, 0, 0]")
    tr = simulate(sc, Canudas(0.5, zeta=3.0), 1, seed=0)
    assert tr.cmd.max() > 2.5
    assert tr.wheels.max() <= 2.5
    assert tr.wheels.min() >= 0.0


class Exploding:
    """Commands a wild spin for the runs of odd index."""

    name = "exploding"

    def __call__(self, e, ref, slip_est):
        wheels = np.tile(np.asarray(ref, dtype=float), (e.shape[0], 1)) / (1 - slip_est)
        wheels[1::2] = [2.5, 0.0]
        return Command(wheels, np.zeros_like(wheels))


def test_a_diverging_run_is_stopped_and_the_others_go_on():
    sc = scenario(
        "simulation.slip={kind: constant, value: [0.2, 0.2]}", "simulation.divergence_limit=1.0"
    )
    tr = simulate(sc, Exploding(), 4, seed=0)
    assert_array_equal(tr.diverged, [False, True, False, True])
    k = tr.diverged_at[1]
    assert 0 < k <= tr.steps
    assert np.linalg.norm(tr.e_true[k, 1]) > 1.0  # the crossing sample is kept
    assert np.linalg.norm(tr.e_true[k - 1, 1]) <= 1.0
    assert np.isnan(tr.e_true[k + 1 :, 1]).all()
    assert np.isnan(tr.wheels[k:, 1]).all()  # nothing commanded after the crossing
    assert tr.diverged_at[0] == tr.steps + 1
    assert np.isfinite(tr.e_true[:, 0]).all()
    assert np.abs(tr.e_true[:, 0]).max() < 1e-9


def test_noise_shape_is_checked():
    sc = scenario()
    with pytest.raises(ValueError, match="noise must have shape"):
        simulate(sc, Canudas(0.5), 2, seed=0, noise=np.zeros((3, 2, 7)))


class StandStill(Exploding):
    """Runs of odd index do not move: their error grows steadily as the reference drives on."""

    def __call__(self, e, ref, slip_est):
        cmd = super().__call__(e, ref, slip_est)
        cmd.wheels[1::2] = 0.0
        return cmd


def _crossing_step(limit):
    sc = scenario(
        "simulation.slip={kind: constant, value: [0.2, 0.2]}",
        f"simulation.divergence_limit={limit}",
        "trajectory.duration=2",
    )
    return simulate(sc, StandStill(), 2, seed=0)


def test_a_run_crossing_the_limit_at_the_last_sample_counts_as_diverged():
    free = _crossing_step(100.0)
    norms = np.linalg.norm(free.e_true[:, 1], axis=-1)
    assert np.all(np.diff(norms) > 0)
    limit = 0.5 * (norms[-1] + norms[-2])  # crossed only by the very last sample
    tr = _crossing_step(limit)
    assert tr.diverged_at[1] == tr.steps
    assert tr.diverged[1]
    assert not tr.diverged[0]
    assert np.isfinite(tr.e_true[-1, 1]).all()


def test_an_initial_error_beyond_the_limit_stops_the_run_at_once():
    sc = scenario("simulation.initial_error=[2, 0, 0]", "simulation.divergence_limit=1.0")
    tr = simulate(sc, Canudas(0.5), 2, seed=0)
    assert_array_equal(tr.diverged_at, [0, 0])
    assert np.isnan(tr.wheels).all()
    assert np.isnan(tr.e_true[1:]).all()
