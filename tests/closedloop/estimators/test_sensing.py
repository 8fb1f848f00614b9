"""The estimators in the closed loop: causal, exact on exact sensors, the oracle left alone."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from slipbench.closedloop import sensors as sn
from slipbench.closedloop.controllers.canudas import Canudas
from slipbench.closedloop.controllers.slip_compensated import SlipCompensated
from slipbench.closedloop.engine import policy as engine_policy
from slipbench.closedloop.estimators import ekf, interval, sensing
from slipbench.closedloop.metrics import ESTIMATOR_METRICS, METRICS, per_run_metrics
from slipbench.closedloop.simulate import simulate
from slipbench.closedloop.traces import ESTIMATOR_TRACE_COLUMNS, trace_columns
from slipbench.config import load_config
from slipbench.design.spec import DesignSpec
from slipbench.experiments.prepare import build_scenario

from ...conftest import PAPER_YAML, ROOT

#: Sensors without noise; a billion counts a turn make the encoders' quantisation ~1e-8.
EXACT = (
    "simulation.sensors={encoders: {counts_per_revolution: 1000000000}, "
    "gyro: {noise_std: 0, noise_bound: 0}, speed_source: {noise_std: 0, noise_bound: 0}}"
)
SHORT = ("trajectory.duration=10", "simulation.engine=numpy")


def _scenario(*items, path=PAPER_YAML):
    cfg = load_config(path, [*SHORT, *items])
    return build_scenario(cfg, DesignSpec.from_config(cfg))


PLANTS = {
    "kinematic": (),
    "lag": ("robot.motor_time_constant=0.05",),
    # a floor of mu 0.3 makes slips of up to 0.21, which design.slip [-0.3, 0.3] does not clip;
    # they jump by more than 0.05 a sample, so the interval assumes rho = 5 /s (0.5 a sample)
    "traction": (
        "simulation.plant=traction",
        "simulation.terrain={friction: 0.3}",
        "design.slip=[-0.3, 0.3]",
        "simulation.estimator_options.slip_rate=5",
    ),
}


@pytest.mark.parametrize("plant", list(PLANTS))
@pytest.mark.parametrize("name", ["ekf", "interval"])
def test_on_exact_sensors_the_estimate_is_the_true_slip_of_the_sample_before(name, plant):
    sc = _scenario(f"simulation.estimator={name}", EXACT, *PLANTS[plant])
    tr = simulate(sc, SlipCompensated(0.5), 3, seed=4)
    assert tr.engine == "numpy"
    lo, hi = sc.slip_bounds
    # causal: the controllers at sample k got the slip of sample k - 1, clipped into the box
    assert_allclose(tr.slip_est[1:], np.clip(tr.slip[:-1], lo, hi), rtol=0, atol=1e-7)
    # ... and not that of sample k itself, which differs (the slip moves, or the plant's slip
    # starts at 0 against the estimate's prior)
    assert np.abs(tr.slip_est - np.clip(tr.slip, lo, hi)).max() > 1e-4
    # at k = 0, nothing measured: the estimator's prior (ekf (0, 0), the interval's midpoint 0)
    assert_array_equal(tr.slip_est[0], np.clip(np.zeros((3, 2)), lo, hi))
    held = (np.abs(tr.slip_est - tr.slip) <= tr.slip_bound).all()
    # the interval's bound is guaranteed (or void: inf); the ekf's 3 sigma is not, and the
    # traction plant's slip jumps faster than its random walk
    assert held if name == "interval" or plant != "traction" else not held


def test_on_a_radius_error_the_estimate_carries_it_as_the_law_believes_it():
    # the encoders count the wheel's turns at the nominal radius: (1 - i_hat) w_hat = (1 - i) s w
    sc = _scenario(
        "simulation.estimator=ekf", EXACT, "simulation.model_error.wheel_radius=[0.02, -0.01]"
    )
    tr = simulate(sc, SlipCompensated(0.5), 2, seed=0)
    want = 1.0 - (1.0 - tr.slip[:-1]) * np.array([1.02, 0.99])
    assert_allclose(tr.slip_est[1:], np.clip(want, *sc.slip_bounds), rtol=0, atol=1e-7)


@pytest.mark.parametrize("name", ["ekf", "interval"])
def test_the_bound_is_the_estimators_own_one_sample_prediction(name):
    sensors = sn.Sensors(
        sn.Encoders(2048, 0.1), sn.Gyro(10.0, 0.002, 0.006), sn.SpeedSource(10.0), 0.1
    )
    if name == "ekf":
        params = ekf.EkfParams.from_sensors(sensors, 0.5, slip_rate_std=0.05)
    else:
        params = interval.IntervalParams.from_sensors(sensors, 0.5, slip_rate=0.5)
    s = sensing.start(params, sensors, 4)
    rng = np.random.default_rng(3)
    for k in range(5):  # measure a few samples, then none: the estimator only predicts
        rims = rng.uniform(0.5, 1.5, (4, 2))
        v, omega = sn.kinematic_truth(rims, np.full((4, 2), 0.2), 0.5)
        s = sensing.advance(params, sensors, s, k, rims, v, omega, sn.sensor_noise(0, k, 4))
    still = sn.Measurements(5, np.zeros((4, 2)), np.zeros(4), 0, np.zeros(4), np.zeros(4, bool), 0)
    module = ekf if name == "ekf" else interval
    _, _, half = module.step(params, s.state, still)
    assert_allclose(half, s.bound, rtol=1e-12)  # the bound served is the predicted half-width
    assert (s.bound > 0).all()


def test_runs_see_their_own_sensor_noise_whatever_the_batch():
    sc = _scenario("simulation.estimator=ekf")
    whole = simulate(sc, SlipCompensated(0.5), 5, seed=9)
    part = simulate(sc, SlipCompensated(0.5), 2, seed=9, first=3)
    assert_array_equal(part.slip_est, whole.slip_est[:, 3:5])
    assert_array_equal(part.slip_bound, whole.slip_bound[:, 3:5])
    other = simulate(sc, SlipCompensated(0.5), 2, seed=10, first=3)
    assert not np.array_equal(other.slip_est, part.slip_est)


def test_a_slip_faster_than_its_rate_voids_the_interval_bound_and_not_the_filters():
    # rho = 0: the interval assumes a constant slip, the paper's slip moves: contradicted
    sc = _scenario(
        "simulation.estimator=interval", EXACT, "simulation.estimator_options.slip_rate=0"
    )
    tr = simulate(sc, SlipCompensated(0.5), 2, seed=0)
    void = np.isinf(tr.slip_bound).any(axis=-1)
    assert void.any()
    first = void.argmax(axis=0)
    for run in range(2):  # void from its first contradiction on
        assert void[first[run] :, run].all()
    spec = sc.metric_spec(np.eye(3), np.ones(3), 0.01)
    m = per_run_metrics(tr, spec)
    assert_allclose(m["slip_bound_void_fraction"], 1.0 - first / sc.steps, rtol=1e-12)
    tr = simulate(_scenario("simulation.estimator=ekf", EXACT), SlipCompensated(0.5), 2, seed=0)
    assert np.isfinite(tr.slip_bound).all()
    assert_array_equal(per_run_metrics(tr, spec)["slip_bound_void_fraction"], [0.0, 0.0])


def test_the_oracle_is_untouched_by_the_estimator_keys():
    base = _scenario()
    tuned = _scenario(
        "simulation.estimator=oracle",
        EXACT,
        "simulation.estimator_options={slip_rate: 0.1, slip_rate_std: 0.01}",
    )
    assert base.estimator is None
    assert tuned.estimator is None
    a = simulate(base, SlipCompensated(0.5), 3, seed=2)
    b = simulate(tuned, SlipCompensated(0.5), 3, seed=2)
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert_array_equal(x.view(np.uint8), y.view(np.uint8), err_msg=f.name)
    assert a.slip_bound is None
    assert set(per_run_metrics(a, base.metric_spec(np.eye(3), np.ones(3)))) == set(METRICS)
    assert not set(ESTIMATOR_TRACE_COLUMNS) & set(trace_columns(a))


def test_an_estimators_runs_have_its_metrics_and_its_bound_in_trace_csv(tmp_path):
    sc = _scenario("simulation.estimator=interval")
    tr = simulate(sc, Canudas(0.5), 2, seed=0)
    m = per_run_metrics(tr, sc.metric_spec(np.eye(3), np.ones(3), 0.5))
    assert set(m) == set(METRICS) | set(ESTIMATOR_METRICS)
    assert_array_equal(m["slip_bound_within_tolerance_fraction"] > 0.9, [True, True])
    path = tr.write_csv(tmp_path / "trace.csv")
    head = path.read_text().splitlines()[0].split(",")
    assert head[-2:] == ESTIMATOR_TRACE_COLUMNS


def test_the_kernel_runs_the_estimators_and_no_note_says_otherwise(monkeypatch):
    said = []
    engine_policy._reset()
    engine_policy.set_listener(said.append)
    monkeypatch.setenv(engine_policy.ENV, "compile")
    try:
        for name in ("ekf", "interval"):
            sc = _scenario(f"simulation.estimator={name}")
            tr = simulate(dataclasses.replace(sc, engine="compiled"), SlipCompensated(0.5), 2, 0)
            ref = simulate(sc, SlipCompensated(0.5), 2, seed=0)
            assert tr.engine == "compiled"
            assert ref.engine == "numpy"
            assert_allclose(tr.slip_bound, ref.slip_bound, rtol=1e-12, atol=0)
    finally:
        engine_policy.set_listener(None)
        engine_policy._reset()
    assert not [line for line in said if "estimator" in line]


def test_on_mujoco_exact_sensors_give_the_measured_slip_of_the_sample_before():
    pytest.importorskip("mujoco")
    for name in ("ekf", "interval"):
        sc = _scenario(
            f"simulation.estimator={name}",
            EXACT,
            "trajectory.duration=3",
            path=ROOT / "configs" / "mujoco.yaml",
        )
        tr = simulate(sc, SlipCompensated(0.5), 2, seed=0)
        assert tr.engine == "mujoco"
        lo, hi = sc.slip_bounds
        # the measured slip counts the chassis' pitch as rim rotation, the encoders do not:
        # measured 2.2e-4 apart over a 10 s paper run
        assert_allclose(tr.slip_est[1:], np.clip(tr.slip[:-1], lo, hi), rtol=0, atol=1e-3)
        assert tr.slip_bound.shape == tr.slip.shape
