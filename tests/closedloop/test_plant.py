"""The plant's imperfections (issue 21): lag, delay, ramp and model error, in both engines."""

from __future__ import annotations

import csv
import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import slipbench
from slipbench.closedloop.controllers import make_controller
from slipbench.closedloop.controllers.base import Command, ControllerContext
from slipbench.closedloop.plant import LAG_SUBSTEPS, PlantModel, replay_poses
from slipbench.closedloop.simulate import run_noise, simulate
from slipbench.closedloop.traces import TRACE_COLUMNS
from slipbench.config import config_sha256, dump_yaml, load_config
from slipbench.config.load import parse_config, yaml_mapping
from slipbench.design import model
from slipbench.experiments.prepare import prepare

from ..conftest import PAPER_YAML

ENGINES = ("numpy", "compiled")
SHORT = {"trajectory.duration": 10.0}
#: Every imperfection on (the sub-steps by their default with lag: LAG_SUBSTEPS).
ALL_ON = {
    "robot.input_delay": 2,
    "robot.motor_time_constant": 0.15,
    "robot.max_wheel_accel": 1.5,
    "simulation.model_error": {"wheel_base": 0.05, "wheel_radius": [0.03, -0.02]},
}
#: Every imperfection written out at its ideal value.
ZEROS = {
    "robot.input_delay": 0,
    "robot.motor_time_constant": 0.0,
    "simulation.model_error": {"wheel_base": 0.0, "wheel_radius": [0.0, 0.0]},
    "simulation.substeps": 1,
}
FIELDS = ("pose", "e_true", "e_meas", "slip_est", "u", "cmd", "wheels", "motor")


@pytest.fixture(scope="module")
def gains(paper_synth):
    return paper_synth


def _run(gains, overrides, engine, name="adaptive", runs=4, seed=7):
    cfg = load_config(PAPER_YAML, {**SHORT, **overrides})
    prep = prepare(cfg, [name])
    sc = dataclasses.replace(prep.scenario, engine=engine)
    ctrl = make_controller(name, prep.controllers[name], ControllerContext.from_gains(gains))
    metric_spec = sc.metric_spec(gains.P, prep.spec.error_max)
    tr = simulate(
        sc, ctrl, runs, seed, noise=run_noise(seed, runs, sc.steps), metric_spec=metric_spec
    )
    assert tr.engine == engine
    return tr, sc


# ------------------------------------------------------------------------- the config keys


def test_the_defaults_are_the_ideal_plant_and_leave_hash_and_dump_alone():
    base = load_config(PAPER_YAML)
    zeros = load_config(PAPER_YAML, {k: v for k, v in ZEROS.items() if k != "simulation.substeps"})
    assert prepare(base).scenario.plant == PlantModel()
    assert prepare(base).scenario.plant.ideal
    assert dump_yaml(zeros) == dump_yaml(base)
    for key in ("input_delay", "motor_time_constant", "max_wheel_accel"):
        assert key not in base.model_dump()["robot"]
    assert "model_error" not in base.model_dump()["simulation"]
    assert "substeps" not in base.model_dump()["simulation"]
    assert base.plant_dict() == {}


def test_plant_keys_do_not_enter_the_design_hash():
    # the design does not depend on the plant: an artefact is not stale when they change
    base = load_config(PAPER_YAML)
    on = load_config(PAPER_YAML, {**ALL_ON, "simulation.substeps": 3})
    assert config_sha256(on) == config_sha256(base)
    assert on.design_dict() == base.design_dict()
    assert on.plant_dict() == {
        "input_delay": 2,
        "motor_time_constant": 0.15,
        "max_wheel_accel": 1.5,
    }
    # ... but a dump (what an artefact stores) keeps them
    assert parse_config(yaml_mapping(dump_yaml(on), "dump")) == on


def test_an_artefact_is_not_resolved_when_only_plant_keys_change(tmp_path, gains):
    from slipbench.experiments.obtain import ensure_gains

    path = gains.save(tmp_path / "paper.h5")
    for over in (ALL_ON, {**ALL_ON, "simulation.substeps": 2}, {"robot.input_delay": 5}):
        outcome = ensure_gains(prepare(load_config(PAPER_YAML, over)), path)
        assert outcome.action == "up-to-date", over
        assert_array_equal(outcome.gains.gains, gains.gains)
    # and an artefact solved with plant keys set serves the ideal plant (its YAML keeps them)
    on = prepare(load_config(PAPER_YAML, ALL_ON))
    with_keys = dataclasses.replace(gains, config_yaml=dump_yaml(on.config))
    path2 = with_keys.save(tmp_path / "on.h5")
    assert ensure_gains(prepare(load_config(PAPER_YAML)), path2).action == "up-to-date"


def test_the_sweep_cache_key_changes_with_the_plant_only_when_set():
    from slipbench.experiments.sweep import CompareRequest, cache_key

    req = CompareRequest(runs=2, seed=0, controllers=("canudas",))
    base = load_config(PAPER_YAML)
    zeros = load_config(PAPER_YAML, {k: v for k, v in ZEROS.items() if k != "simulation.substeps"})
    assert cache_key(zeros, req) == cache_key(base, req)
    keys = {cache_key(base, req)}
    for key, value in [*ALL_ON.items(), ("simulation.substeps", 2)]:
        keys.add(cache_key(load_config(PAPER_YAML, {key: value}), req))
    assert len(keys) == 1 + len(ALL_ON) + 1
    assert cache_key(load_config(PAPER_YAML, ALL_ON), None) == cache_key(base, None)


def test_substeps_default_to_one_without_lag_and_to_the_rule_with_it():
    base = prepare(load_config(PAPER_YAML)).scenario.plant
    lag = prepare(load_config(PAPER_YAML, {"robot.motor_time_constant": 0.2})).scenario.plant
    given = prepare(
        load_config(PAPER_YAML, {"robot.motor_time_constant": 0.2, "simulation.substeps": 7})
    ).scenario.plant
    assert (base.substeps, lag.substeps, given.substeps) == (1, LAG_SUBSTEPS, 7)


# ------------------------------------------------------------------------- the motor lag


class Constant:
    """A law that commands the same wheel speeds at every sample."""

    name = "constant"

    def __init__(self, wheels):
        self.wheels = np.asarray(wheels, dtype=float)

    def __call__(self, e, ref, slip_est):
        w = np.broadcast_to(self.wheels, (e.shape[0], 2)).copy()
        return Command(w, np.zeros_like(w))


QUIET = {
    "trajectory": {"kind": "line", "speed": 1.0, "duration": 3.0},
    "simulation.initial_error": [0.0, 0.0, 0.0],
    "simulation.noise": {"position_std": 0.0, "heading_std": 0.0, "slip_std": 0.0},
    "simulation.slip": {"kind": "constant", "value": [0.2, 0.1]},
}


@pytest.mark.parametrize("substeps", [1, 5])
def test_the_lag_is_the_exact_first_order_response_to_a_constant_command(substeps):
    tau, c = 0.37, np.array([1.2, 0.9])
    cfg = load_config(
        PAPER_YAML,
        {**QUIET, "robot.motor_time_constant": tau, "simulation.substeps": substeps},
    )
    sc = prepare(cfg).scenario
    tr = simulate(sc, Constant(c), 1, 0)
    T, N = sc.sample_time, sc.steps
    m0 = np.clip(sc.ref_wheels[0], 0.0, sc.max_wheel_speed)  # the rim speeds at t_0
    t = T * np.arange(1, N + 1)[:, None]
    closed = c + (m0 - c) * np.exp(-t / tau)  # v(t) = c + (v0 - c) exp(-t / tau)
    assert_allclose(tr.motor[:, 0], closed, rtol=0, atol=1e-13)
    assert_array_equal(tr.wheels[:, 0], np.broadcast_to(c, (N, 2)))
    # the heading integrates omega exactly: the integral of the lag, in closed form
    integral = c * t + (m0 - c) * tau * (1.0 - np.exp(-t / tau))
    eff = integral * (1.0 - np.array([0.2, 0.1]))
    theta = sc.ref_poses[0, 2] + (eff[:, 0] - eff[:, 1]) / sc.wheel_base
    assert_allclose(tr.pose[1:, 0, 2], theta, rtol=0, atol=1e-12)


def test_equal_wheels_travel_the_closed_form_distance():
    tau, c = 0.25, 1.3
    cfg = load_config(
        PAPER_YAML,
        {
            **QUIET,
            "robot.motor_time_constant": tau,
            "simulation.slip": {"kind": "constant", "value": [0.15, 0.15]},
            "trajectory": {"kind": "line", "speed": 1.0, "duration": 3.0},
        },
    )
    sc = prepare(cfg).scenario
    tr = simulate(sc, Constant([c, c]), 1, 0)
    t = sc.sample_time * np.arange(sc.steps + 1)
    dist = (c * t + (1.0 - c) * tau * (1.0 - np.exp(-t / tau))) * 0.85
    moved = np.hypot(*(tr.pose[:, 0, :2] - tr.pose[0, 0, :2]).T)
    assert_allclose(moved, dist, rtol=0, atol=1e-12)


# ------------------------------------------------------------------- delay, ramp, scale


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("d", [1, 3])
def test_a_delay_of_d_samples_applies_the_commands_d_samples_later(gains, engine, d):
    tr, sc = _run(gains, {"robot.input_delay": d}, engine)
    vmax = sc.max_wheel_speed
    alive = tr.diverged_at > tr.steps
    assert alive.all()
    assert_array_equal(tr.wheels[d:], np.clip(tr.cmd[:-d], 0.0, vmax))
    first = np.broadcast_to(np.clip(sc.ref_wheels[:d, None, :], 0.0, vmax), tr.wheels[:d].shape)
    assert_array_equal(tr.wheels[:d], first)
    ideal, _ = _run(gains, {}, engine)
    assert not np.array_equal(tr.pose, ideal.pose)


@pytest.mark.parametrize("engine", ENGINES)
def test_the_ramp_is_never_exceeded(gains, engine):
    accel = 0.8
    over = {"robot.max_wheel_accel": accel, "simulation.initial_error": [0.5, -0.5, 0.3]}
    tr, sc = _run(gains, over, engine)
    step = accel * sc.sample_time
    start = np.clip(sc.ref_wheels[0], 0.0, sc.max_wheel_speed)
    w = np.concatenate([np.broadcast_to(start, (1, tr.runs, 2)), tr.wheels])
    change = np.abs(np.diff(w, axis=0))
    assert np.nanmax(change) <= step * (1 + 1e-12)
    assert np.nanmax(change) >= step * (1 - 1e-12), "the test must make the ramp bind"
    assert (tr.wheels >= 0.0).all()
    assert (tr.wheels <= sc.max_wheel_speed).all()


@pytest.mark.parametrize("engine", ENGINES)
def test_the_radius_error_scales_the_delivered_speeds(gains, engine):
    eps = [0.04, -0.03]
    tr, _ = _run(gains, {"simulation.model_error.wheel_radius": eps}, engine)
    assert_allclose(tr.motor, tr.wheels * (1.0 + np.array(eps)), rtol=1e-15, atol=0)


# ------------------------------------------------------------- zero imperfections: today


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", ["canudas", "adaptive", "ltv_unicycle"])
def test_every_imperfection_at_zero_reproduces_the_ideal_traces_bit_for_bit(gains, engine, name):
    ideal, sc = _run(gains, {}, engine, name)
    zeros, _ = _run(gains, ZEROS, engine, name)
    for f in FIELDS:
        assert_array_equal(getattr(zeros, f), getattr(ideal, f), err_msg=f)
    assert_array_equal(zeros.sums.values, ideal.sums.values)
    assert_array_equal(ideal.motor, ideal.wheels)
    if engine == "numpy":  # today's plant: one exact arc of (3) on the applied speeds
        k = np.arange(ideal.steps)
        nxt = model.zoh_step(ideal.pose[k], ideal.wheels, ideal.slip, sc.wheel_base, sc.sample_time)
        assert_array_equal(ideal.pose[1:], nxt)


# ------------------------------------------------------------------------------ replay


def _read_csv(path):
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == TRACE_COLUMNS
    data = np.array([[float(v) for v in r] for r in rows[1:]])
    return {name: data[:, j] for j, name in enumerate(TRACE_COLUMNS)}


@pytest.mark.parametrize("engine", ENGINES)
def test_a_trace_with_delay_and_lag_replays_from_its_own_columns(gains, tmp_path, engine):
    over = {**ALL_ON, "simulation.engine": engine}
    cfg = load_config(PAPER_YAML, {**SHORT, **over})
    tr = slipbench.simulate(cfg, gains, controller="adaptive", seed=2)
    assert tr.engine == engine
    prep = prepare(cfg)
    sc = prep.scenario
    plant = sc.plant
    motor0 = plant.initial_motor(sc.ref_wheels[0], sc.max_wheel_speed)
    args = (plant, sc.wheel_base, sc.sample_time, motor0)
    # from the arrays: the same arithmetic, so exact for the reference loop
    poses = replay_poses(tr.pose[0, 0], tr.wheels[:, 0], tr.motor[:, 0], tr.slip[:, 0], *args)
    assert_allclose(poses, tr.pose[:, 0], rtol=0, atol=0 if engine == "numpy" else 1e-11)
    # and from trace.csv (10 significant digits)
    col = _read_csv(tr.write_csv(tmp_path / "trace.csv"))
    N = tr.steps

    def pair(a, b):
        return np.column_stack([col[a][:N], col[b][:N]])

    wheels, motor, slip = pair("v_r", "v_l"), pair("v_r_motor", "v_l_motor"), pair("i_r", "i_l")
    pose0 = np.array([col["x"][0], col["y"][0], col["theta"][0]])
    poses = replay_poses(pose0, wheels, motor, slip, *args)
    logged = np.column_stack([col["x"], col["y"], col["theta"]])
    assert_allclose(poses, logged, rtol=0, atol=1e-7)
    # the recorded rim speeds are the lag's ends: s w_k + (m_(k-1) - s w_k) q^S
    q, _ = plant.lag(sc.sample_time)
    target = wheels * plant.wheel_scale()
    start = np.vstack([motor0, motor[:-1]])
    assert_allclose(motor, target + (start - target) * q**plant.substeps, rtol=0, atol=1e-8)
    # the delay: the applied speeds are the commands two samples earlier, ramped
    assert_allclose(wheels[:2], np.clip(sc.ref_wheels[:2], 0, sc.max_wheel_speed), rtol=1e-9)


def test_lag_constants_are_the_exact_sub_step_decay_and_mean():
    pl = PlantModel.of(motor_time_constant=0.2, substeps=4)
    q, g = pl.lag(0.1)
    h = 0.1 / 4
    assert q == pytest.approx(math.exp(-h / 0.2), rel=1e-15)
    assert g == pytest.approx((0.2 / h) * (1.0 - math.exp(-h / 0.2)), rel=1e-14)
    assert PlantModel().lag(0.1) == (0.0, 0.0)
    assert PlantModel.of(max_wheel_accel=2.0).ramp(0.1) == pytest.approx(0.2)
    assert PlantModel().ramp(0.1) == math.inf
