"""A slip estimator run on a recording of its sensors (:mod:`slipbench.closedloop.estimators.
replay`): a recording of the simulated sensors replays to the simulation's own estimates and
bounds, causally; the interval holds the true slip in every sample on bounded noise; samples
off the grid, missing or late are handled as the docstring says."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from slipbench.closedloop.controllers.slip_compensated import SlipCompensated
from slipbench.closedloop.estimators import replay
from slipbench.closedloop.simulate import simulate

from .recording import recorded, simulated_measurements
from .test_sensing import _scenario

SEED = 5


@pytest.fixture(scope="module", params=["interval", "ekf"])
def run(request):
    sc = _scenario(f"simulation.estimator={request.param}", "trajectory.duration=20")
    tr = simulate(sc, SlipCompensated(0.5), 3, seed=SEED)
    return sc, tr


def _times(tr) -> np.ndarray:
    return np.rint(tr.t * 1e9).astype(np.int64)


def test_the_grid_holds_the_samples_of_a_recording_as_the_sensors_delivered_them(run):
    sc, tr = run
    ms = simulated_measurements(sc, tr, 1, SEED)
    edges = replay.control_grid(int(_times(tr)[-1]), sc.sample_time)
    assert edges.size == tr.steps + 2  # samples 0 .. N, and the end of the last
    got = replay.measurements(recorded(ms, sc.sensors), edges, sc.sensors.speed_source.latency)
    assert len(got) == tr.steps
    for want, have in zip(ms, got, strict=True):
        assert have.sample == want.sample
        assert have.gyro_samples == want.gyro_samples
        assert have.speed_samples == want.speed_samples
        assert_array_equal(have.speed_valid, want.speed_valid)
        assert_allclose(have.encoder_speed, want.encoder_speed, rtol=1e-15, atol=0)
        if want.gyro_samples:
            assert_allclose(have.gyro, want.gyro, rtol=1e-15, atol=0)
        if want.speed_valid[0]:
            assert_allclose(have.speed, want.speed, rtol=1e-15, atol=0)


def test_a_recording_of_the_simulated_sensors_replays_to_the_simulations_estimates(run):
    sc, tr = run
    params = sc.estimator
    for r in range(tr.runs):
        samples = recorded(simulated_measurements(sc, tr, r, SEED), sc.sensors)
        out = replay.replay(params, sc.sensors, samples, _times(tr), sc.slip_bounds)
        # the estimate the controllers got at sample k, from the samples before t_k only
        assert_allclose(out.estimate[:-1], tr.slip_est[:, r], rtol=0, atol=1e-12)
        assert_allclose(out.bound[:-1], tr.slip_bound[:, r], rtol=0, atol=1e-12)
        assert_array_equal(out.estimate, np.clip(out.unclipped, *sc.slip_bounds))
        assert out.samples == tr.steps + 1
        assert out.without_wheels == 0


@pytest.mark.parametrize("run", ["interval"], indirect=True)  # the ekf's 3 sigma: a statistic
def test_the_interval_holds_the_true_slip_in_every_sample_on_bounded_noise(run):
    sc, tr = run
    for r in range(tr.runs):
        samples = recorded(simulated_measurements(sc, tr, r, SEED), sc.sensors)
        out = replay.replay(sc.estimator, sc.sensors, samples, _times(tr), sc.slip_bounds)
        error = np.abs(out.unclipped[:-1] - tr.slip[:, r])
        assert (error <= out.bound[:-1]).all()
        assert np.isfinite(out.bound).all()  # never void: the assumptions held
        assert out.bound[0, 0] > 1.0  # the prior's half range and a sample's rho T_m
        assert (out.bound[1:] < 0.2).all()  # then contracted by every sample's measurements


def test_a_log_at_another_rate_gets_the_estimate_of_the_control_sample_it_falls_in(run):
    sc, tr = run
    samples = recorded(simulated_measurements(sc, tr, 0, SEED), sc.sensors)
    on_grid = replay.replay(sc.estimator, sc.sensors, samples, _times(tr), sc.slip_bounds)
    # a pose topic at 4 times the control rate
    T_ns = round(sc.sample_time * 1e9)
    fine = np.arange(0, int(_times(tr)[-1]) + 1, T_ns // 4)
    out = replay.replay(sc.estimator, sc.sensors, samples, fine, sc.slip_bounds)
    k = fine // T_ns
    assert_array_equal(out.estimate, on_grid.estimate[k])
    assert_array_equal(out.bound, on_grid.bound[k])


def test_samples_without_wheel_speeds_are_not_used_and_the_interval_grows(run):
    sc, tr = run
    samples = recorded(simulated_measurements(sc, tr, 0, SEED), sc.sensors)
    full = replay.replay(sc.estimator, sc.sensors, samples, _times(tr), sc.slip_bounds)
    gap = (samples.wheel_t > 50e8) & (samples.wheel_t < 60e8)  # 10 samples without wheels
    holed = dataclasses.replace(samples, wheel_t=samples.wheel_t[~gap], wheel=samples.wheel[~gap])
    out = replay.replay(sc.estimator, sc.sensors, holed, _times(tr), sc.slip_bounds)
    assert out.without_wheels == 10
    k = np.arange(51, 61)  # the estimates made from the samples of the gap
    assert (out.bound[k[1:]] > out.bound[k[:-1]]).all()  # predicted only: it grows
    assert (out.bound[k] > full.bound[k]).all()
    assert_array_equal(out.estimate[:51], full.estimate[:51])  # causal: nothing earlier moved
    if type(sc.estimator).__name__ == "IntervalParams":
        assert (np.abs(out.unclipped[:-1] - tr.slip[:, 0]) <= out.bound[:-1]).all()
