"""The oracle estimator is the closed loop's own slip estimate, bit for bit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import slipbench
from slipbench.closedloop.controllers import make_controller
from slipbench.closedloop.controllers.base import ControllerContext
from slipbench.closedloop.estimators import oracle
from slipbench.closedloop.simulate import NOISE_COLUMNS, run_noise, simulate
from slipbench.experiments.prepare import prepare

from ...conftest import PAPER_YAML

SLIP = [NOISE_COLUMNS.index("slip_r"), NOISE_COLUMNS.index("slip_l")]


@pytest.mark.parametrize("bound", [None, 0.02])
def test_the_oracle_is_the_simulators_estimate_bit_for_bit(paper_gains, bound):
    over = {"trajectory.duration": 10.0, "simulation.noise.slip_std": 0.05}
    if bound is not None:
        over["simulation.noise.slip_error_bound"] = bound
    prep = prepare(slipbench.load_config(PAPER_YAML, over), ["slip_compensated"])
    sc = dataclasses.replace(prep.scenario, engine="numpy")
    law = make_controller(
        "slip_compensated",
        prep.controllers["slip_compensated"],
        ControllerContext.from_gains(paper_gains),
    )
    runs, seed = 5, 21
    z = run_noise(seed, runs, sc.steps)
    tr = simulate(sc, law, runs, seed, noise=z)
    assert not (tr.diverged_at <= sc.steps).any()

    params = oracle.OracleParams(
        slip_std=sc.slip_std,
        slip_bounds=tuple(sc.slip_bounds),
        slip_error_bound=sc.slip_error_bound,
    )
    state = oracle.initial_state(runs)
    for k in range(sc.steps):
        state, est, half = oracle.step(
            params, state, oracle.OracleMeasurements(tr.slip[k], z[k][:, SLIP])
        )
        assert_array_equal(est.view(np.int64), tr.slip_est[k].view(np.int64))
        assert_array_equal(half, np.full((runs, 2), sc.slip_error_bound))
    assert_array_equal(state.clipped, tr.slip_clipped)
    assert tr.slip_clipped.sum() > 0  # the design-box clip acted: the count is tested


def test_the_oracles_error_is_within_its_half_width_inside_the_box():
    slip = np.full((1000, 2), 0.2)
    z = np.linspace(-4, 4, 2000).reshape(1000, 2)
    params = oracle.OracleParams(0.05, (0.1, 0.3), 0.02)
    _, est, half = oracle.step(
        params, oracle.initial_state(1000), oracle.OracleMeasurements(slip, z)
    )
    assert np.abs(est - slip).max() == pytest.approx(0.02)
    assert (np.abs(est - slip) <= half).all()
    unbounded = oracle.OracleParams(0.05, (0.1, 0.3))
    _, est, half = oracle.step(
        unbounded, oracle.initial_state(1000), oracle.OracleMeasurements(slip, z)
    )
    assert (half == math.inf).all()
    assert np.abs(est - slip).max() == pytest.approx(0.1)  # the design box clips it
