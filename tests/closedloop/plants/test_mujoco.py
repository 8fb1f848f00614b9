"""The MuJoCo plant: the measured slip, the closed loop against ``mujoco.rollout``, its
agreement with the kinematic plant, the traction limit, and its bad inputs.

The tests that need MuJoCo skip without the extra (``pip install 'slipbench[physics]'``;
``make test-slow`` installs it); the slow ones (full 60 s paper runs) are the second tier.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import replace

import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose, assert_array_equal

from slipbench.closedloop.controllers.adaptive import Adaptive
from slipbench.closedloop.controllers.base import Command
from slipbench.closedloop.controllers.canudas import Canudas
from slipbench.closedloop.controllers.slip_compensated import SlipCompensated
from slipbench.closedloop.metrics import per_run_metrics
from slipbench.closedloop.plants import mjcf
from slipbench.closedloop.plants.body import GRAVITY, Body, Physics, Terrain
from slipbench.closedloop.simulate import run_noise, simulate
from slipbench.config import load_config
from slipbench.design.spec import DesignSpec
from slipbench.experiments.prepare import build_scenario

from ...conftest import PAPER_YAML, ROOT, run_child

MUJOCO_YAML = ROOT / "configs" / "mujoco.yaml"


def _mujoco():
    return pytest.importorskip("mujoco")


def _plant():
    _mujoco()
    from slipbench.closedloop.plants import mujoco as plant

    return plant


def scenario(*overrides, path=PAPER_YAML):
    cfg = load_config(path, ["simulation.plant=mujoco", *overrides])
    return build_scenario(cfg, DesignSpec.from_config(cfg))


SHORT = "trajectory.duration=3.0"


# ------------------------------------------------------------------ the measured slip


def _robot():
    return _plant().build_robot(Physics("mujoco", Body.derive(0.5)), 0.1)


def _states(robot, pose, wheels, pitch_rate=None):
    """FULLPHYSICS states of a chassis whose axle centre follows ``pose`` (S + 1, 3) and whose
    wheel joint angles are ``wheels`` (S + 1, 2); the chassis pitches with ``pitch_rate``
    (S + 1,) [rad/s] about its y axis (MuJoCo's convention: a step's rotation is h times its
    new velocity)."""
    m = robot.model
    steps = pose.shape[0]
    h = robot.timestep
    rate = np.zeros(steps) if pitch_rate is None else pitch_rate
    pitch = np.concatenate([[0.0], np.cumsum(h * rate[1:])])
    states = np.zeros((1, steps, 1 + m.nq + m.nv))
    c, d = robot.chassis_qpos, robot.chassis_dof
    for j in range(steps):
        yaw, tilt = pose[j, 2], pitch[j]
        q_yaw = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
        q_pitch = np.array([math.cos(tilt / 2), 0, math.sin(tilt / 2), 0])
        q = np.empty(4)
        _mujoco().mju_mulQuat(q, q_yaw, q_pitch)
        qpos = states[0, j, 1 : 1 + m.nq]
        qpos[c : c + 3] = [pose[j, 0], pose[j, 1], robot.wheel_radius]
        qpos[c + 3 : c + 7] = q
        qpos[robot.wheel_qpos] = wheels[j] - tilt  # the joint turns against the chassis' pitch
        states[0, j, 1 + m.nq + d + 4] = rate[j]  # body-frame angular velocity about y
    return states


def _arc(v, omega, steps, h, theta0=0.3):
    t = np.arange(steps + 1) * h
    theta = theta0 + omega * t
    if omega == 0:
        x, y = v * t * math.cos(theta0), v * t * math.sin(theta0)
    else:
        rho = v / omega
        x = rho * (np.sin(theta) - math.sin(theta0))
        y = -rho * (np.cos(theta) - math.cos(theta0))
    return np.column_stack([x, y, theta])


def test_rolling_without_slip_measures_zero_slip_and_no_skid_on_a_line_and_an_arc():
    robot = _robot()
    S, h, r, b = robot.substeps, robot.timestep, robot.wheel_radius, robot.wheel_base
    for v, omega in ((1.0, 0.0), (0.9, 2.0)):
        pose = _arc(v, omega, S, h)
        t = np.arange(S + 1) * h
        wheels = np.column_stack([(v + omega * b / 2) * t / r, (v - omega * b / 2) * t / r])
        slip, skid, xy, turn = _plant().measure_sample(robot, _states(robot, pose, wheels), 0.1)
        # the hubs' chords at the mid heading: arc length to (omega h)^2 / 24 = 1.7e-7
        assert_allclose(slip, 0.0, atol=1e-6)
        assert_allclose(skid, 0.0, atol=1e-9)
        assert_allclose(xy[0], pose[-1, :2], atol=1e-12)
        assert_allclose(turn, omega * S * h, rtol=1e-12, atol=1e-15)


def test_a_wheel_spinning_on_the_spot_slips_fully_and_sliding_sideways_is_skid():
    robot = _robot()
    S, h, r = robot.substeps, robot.timestep, robot.wheel_radius
    t = np.arange(S + 1) * h
    still = np.zeros((S + 1, 3))
    spin = np.column_stack([10 * t, -4 * t])  # rad/s
    slip, skid, _, _ = _plant().measure_sample(robot, _states(robot, still, spin), 0.1)
    assert_allclose(slip, [[1.0, 1.0]], atol=1e-12)
    assert_allclose(skid, 0.0, atol=1e-12)
    # rolling forward at 1 m/s along x while sliding at 0.2 m/s along y (heading 0)
    sideways = np.column_stack([1.0 * t, 0.2 * t, np.zeros(S + 1)])
    roll = np.column_stack([t / r, t / r])
    slip, skid, _, _ = _plant().measure_sample(robot, _states(robot, sideways, roll), 0.1)
    assert_allclose(slip, 0.0, atol=1e-12)
    assert_allclose(skid, [0.2], rtol=1e-9)


def test_slip_is_zero_where_the_rim_barely_moves_and_the_chassis_rocking_is_no_slip():
    robot = _robot()
    S, h, r = robot.substeps, robot.timestep, robot.wheel_radius
    t = np.arange(S + 1) * h
    still = np.zeros((S + 1, 3))
    creep = np.column_stack([1e-9 * t, np.zeros(S + 1)]) / r  # rim distance 1e-10 m
    slip, _, _, _ = _plant().measure_sample(robot, _states(robot, still, creep), 0.1)
    assert_array_equal(slip, [[0.0, 0.0]])  # undefined: recorded as 0
    # rolling at 0.5 m/s while the chassis rocks on its casters (the joint angle is not the
    # wheel's rotation then: the measured slip must not see the rocking)
    pose = _arc(0.5, 0.0, S, h)
    rock = 0.08 * np.sin(2 * np.pi * t / 0.05)
    wheels = np.column_stack([0.5 * t / r, 0.5 * t / r])
    slip, _, _, _ = _plant().measure_sample(robot, _states(robot, pose, wheels, rock), 0.1)
    assert_allclose(slip, 0.0, atol=1e-12)


# ------------------------------------------------------------------ the closed loop


class _Fixed:
    """A 'law' that asks for fixed wheel speeds whatever the error (to make a run diverge)."""

    name = "fixed"

    def __init__(self, wheels):
        self.wheels = np.asarray(wheels, dtype=float)

    def __call__(self, e, ref, slip_est):
        n = e.shape[0]
        return Command(np.broadcast_to(self.wheels, (n, 2)).copy(), np.zeros((n, 2)))


def test_the_estimate_is_the_previous_samples_measured_slip_with_the_configs_noise():
    _mujoco()
    sc = scenario(SHORT, "design.slip=[0.0, 0.25]", "simulation.noise.slip_error_bound=0.015")
    n = 3
    tr = simulate(sc, Canudas(0.5), n, seed=4)
    assert tr.engine == "mujoco"
    N = sc.steps
    assert tr.lateral_skid.shape == (N, n)
    assert np.isfinite(tr.lateral_skid).all()
    z = run_noise(4, n, N)
    lo, hi = sc.slip_bounds
    previous = np.concatenate([np.zeros((1, n, 2)), tr.slip[:-1]])
    raw = previous + np.clip(sc.slip_std * z[..., 3:5], -0.015, 0.015)
    assert_array_equal(tr.slip_est, np.clip(raw, lo, hi))
    assert_array_equal(tr.slip_clipped, (np.clip(raw, lo, hi) != raw).sum(axis=(0, 2)))
    assert_array_equal(tr.slip_outside, ((tr.slip < lo) | (tr.slip > hi)).sum(axis=(0, 2)))
    # the measured pose noise is the kinematic loop's: the error the law saw
    seen = tr.e_meas - tr.e_true[:-1]
    assert 0.0 < np.abs(seen).max() < 0.1
    # the wheels follow their commands (rim speeds at the sample's end)
    assert np.abs(tr.motor[5:] - tr.wheels[5:]).max() < 0.02


def test_a_run_is_the_same_in_any_batch_and_its_sums_are_those_of_its_traces():
    _mujoco()
    sc = scenario(SHORT)
    one = simulate(sc, SlipCompensated(0.5), 1, seed=2, first=1)
    spec = sc.metric_spec(np.eye(3), np.ones(3))
    three = simulate(sc, SlipCompensated(0.5), 3, seed=2, metric_spec=spec)
    assert_array_equal(one.pose[:, 0], three.pose[:, 1])  # MuJoCo runs every state alone
    assert_array_equal(one.slip[:, 0], three.slip[:, 1])
    kept = simulate(sc, SlipCompensated(0.5), 3, seed=2, metric_spec=spec, keep=1)
    assert kept.runs == 1
    assert kept.lateral_skid.shape[1] == 1
    assert_array_equal(kept.sums.physics, three.sums.physics)
    metrics = per_run_metrics(three, spec)
    assert_allclose(
        metrics["lateral_skid_max"], np.nanmax(three.lateral_skid, axis=0), rtol=0, atol=0
    )
    assert_allclose(metrics["slip_outside_range_fraction"], three.slip_outside / (2 * sc.steps))


def test_a_diverged_run_is_stopped_and_nan_after_it_as_on_the_numpy_loop():
    _mujoco()
    sc = replace(scenario(SHORT), divergence_limit=1.0)
    tr = simulate(sc, _Fixed([2.5, 0.0]), 2, seed=0)  # spins on the spot: leaves the limit
    at = tr.diverged_at
    assert (at <= sc.steps).all()
    k = int(at[0])
    assert np.isfinite(tr.pose[k, 0]).all()
    assert np.isnan(tr.pose[k + 1 :, 0]).all()
    assert np.isfinite(tr.slip[k - 1, 0]).all()
    assert np.isnan(tr.slip[k:, 0]).all()
    assert np.isnan(tr.lateral_skid[k:, 0]).all()
    assert np.linalg.norm(tr.e_true[k, 0]) > 1.0 >= np.linalg.norm(tr.e_true[k - 1, 0])


def test_the_plants_imperfections_apply_before_the_physics():
    _mujoco()
    base = scenario(SHORT, "simulation.noise={position_std: 0, heading_std: 0, slip_std: 0}")
    from slipbench.closedloop.plant import PlantModel

    assert_array_equal(
        simulate(base, Canudas(0.5), 1, seed=0).pose, simulate(base, Canudas(0.5), 1, 0).pose
    )  # deterministic

    lagged = simulate(replace(base, plant=PlantModel.of(input_delay=2)), Canudas(0.5), 1, 0)
    # the first two samples apply the reference wheel speeds, then the command of k - 2
    assert_allclose(lagged.wheels[:2, 0], np.clip(base.ref_wheels[:2], 0, 2.5))
    assert_allclose(lagged.wheels[2:, 0], np.clip(lagged.cmd[:-2, 0], 0, 2.5))
    bigger = simulate(
        replace(base, plant=PlantModel.of(wheel_radius_error=(0.1, 0.1))), Canudas(0.5), 1, 0
    )
    # a 10 % larger wheel: the rim turns 10 % faster than the command asks
    ratio = bigger.motor[10:, 0] / bigger.wheels[10:, 0]
    assert_allclose(np.median(ratio), 1.1, rtol=2e-3)


class _StepLoop:
    """A stand-in for ``mujoco.rollout.Rollout``: a plain ``mj_step`` loop per run, with one
    ``MjData`` per run kept from call to call, so the constraint solver's warm start carries
    over (MuJoCo's rollout zeroes it at every call)."""

    def __init__(self, nthread=0):
        self.data = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def rollout(self, model, datas, state0, control, *, nstep, control_spec):
        mujoco = _mujoco()
        full = mujoco.mjtState.mjSTATE_FULLPHYSICS
        out = np.empty((state0.shape[0], nstep, state0.shape[1]))
        for i in range(state0.shape[0]):
            d = self.data.setdefault(i, mujoco.MjData(model))
            mujoco.mj_setState(model, d, state0[i], full)  # the warm start is not state
            for j in range(nstep):
                mujoco.mj_setState(model, d, control[i, j], control_spec)
                mujoco.mj_step(model, d)
                mujoco.mj_getState(model, d, out[i, j], full)
        return out, None


def _step_loop_gap(monkeypatch, seconds: float) -> float:
    """The largest distance [m] between the poses of the closed loop on ``mujoco.rollout`` and
    on :class:`_StepLoop` (canudas, 2 runs of the paper config)."""
    _mujoco()
    from mujoco import rollout

    sc = scenario(f"trajectory.duration={seconds}")
    fast = simulate(sc, Canudas(0.5), 2, seed=0)
    with monkeypatch.context() as m:
        m.setattr(rollout, "Rollout", _StepLoop)
        plain = simulate(sc, Canudas(0.5), 2, seed=0)
    return float(np.abs(fast.pose[..., :2] - plain.pose[..., :2]).max())


def test_rollout_agrees_with_a_plain_step_loop_to_the_solvers_tolerance(monkeypatch):
    """The closed loop on one ``mujoco.rollout`` call per sample (the solver starts cold each
    call) against a step loop that carries the warm start: 3 s of the paper config.  Not bit
    for bit (the test sees them differ); measured 7e-15 m apart after 3 s and 6.5e-12 m over a
    60 s run (the slow test; the prototype of issue 32 measured 6.5e-7 m, with other contact
    settings); tolerance 1e-9 m."""
    gap = _step_loop_gap(monkeypatch, 3.0)
    assert 0.0 < gap < 1e-9


@pytest.mark.slow
def test_rollout_agrees_with_a_plain_step_loop_over_a_paper_run(monkeypatch):
    """The same over the paper's 60 s; tolerance 1e-9 m."""
    gap = _step_loop_gap(monkeypatch, 60.0)
    assert 0.0 < gap < 1e-9


# ------------------------------------------------------------------ traction


def _launch(mu: float, speed: float = 1.0, samples: int = 3):
    """The robot at rest asked for ``speed`` [m/s] on both wheels for ``samples`` samples on a
    floor of friction mu: (the slip of each sample (samples, 2), the chassis speed at the end
    [m/s])."""
    mujoco = _mujoco()
    from mujoco import rollout

    plant = _plant()
    robot = plant.build_robot(Physics("mujoco", Body.derive(0.5), Terrain(friction=mu)), 0.1)
    m = robot.model
    state = plant.initial_state(robot, np.zeros(3), np.zeros(2))[None]
    u = np.zeros((1, robot.substeps, m.nu))
    u[:, :, robot.actuators] = speed / robot.wheel_radius
    slips = []
    for _ in range(samples):
        states, _ = rollout.rollout(m, mujoco.MjData(m), state, u)
        path = np.concatenate([state[:, None], states], axis=1)
        slips.append(plant.measure_sample(robot, path, 0.1)[0][0])
        state = states[:, -1].copy()
    return np.array(slips), float(state[0, 1 + m.nq + robot.chassis_dof])


def test_the_wheels_creep_below_the_traction_limit_and_spin_above_it():
    body = Body.derive(0.5)
    # on mu = 1 the motors' 5.9 N m (59 N at the rim: 5.9 m/s^2) stay below mu N: creep only,
    # and the robot reaches the 1 m/s asked for within the 0.3 s
    slip, v = _launch(1.0)
    assert np.abs(slip[0]).max() < 5e-3
    assert_allclose(v, 1.0, rtol=2e-3)
    accel = 2 * body.wheel_torque / body.wheel_radius / body.mass
    assert 0.1 * accel < 1.0  # (it got there torque-limited in the first sample)
    # on mu = 0.1 the same motors ask for 6 times the grip: the wheels spin, and the robot
    # accelerates at the traction limit mu g (measured 94 % of it over 0.3 s: a sliding tyre
    # chatters on MuJoCo's soft contact, see slipbench/closedloop/plants/mjcf.py)
    slip, v = _launch(0.1)
    assert (slip > 0.5).all()
    assert 0.85 < v / (0.1 * GRAVITY * 0.3) < 1.0


def test_rolling_resistance_is_a_torque_of_c_rr_n_r_against_each_wheels_rolling():
    plant = _plant()
    body = Body.derive(0.5)
    sand = Terrain(
        friction=1.0,
        rolling_resistance=0.2,
        patches=np.array([[-1.0, 1.0, -0.5, 0.0]]),  # under the right wheel only
        patch_friction=np.array([1.0]),
        patch_rolling_resistance=np.array([0.05]),
    )
    physics = Physics("mujoco", body, sand)
    robot = plant.build_robot(physics, 0.1)
    moving = plant.initial_state(robot, np.zeros(3), np.array([1.0, -0.005]))
    resting = plant.initial_state(robot, np.array([5.0, 5.0, 0.0]), np.zeros(2))
    torque = plant.rolling_torque(robot, physics, np.stack([moving, resting]))
    n_r = body.weight_per_wheel * body.wheel_radius
    # right wheel on the patch (0.05), left off it (0.2) and turning backwards at half the
    # linear zone's speed; at rest no torque
    assert_allclose(torque[0], [-0.05 * n_r, 0.2 * n_r * 0.5], rtol=1e-9)
    assert_allclose(torque[1], 0.0, atol=1e-12)


def test_the_servos_hold_their_speed_against_the_rolling_resistance():
    """On c_rr = 0.2 each servo needs c_rr N r = 1.98 N m to roll: its wheel turns slower
    than commanded by that torque over kv (6.7 mm/s at the rim); on a hard floor it does not."""
    _mujoco()
    body = Body.derive(0.5)
    lag = []
    for crr in (0.0, 0.2):
        sc = scenario(
            "trajectory={kind: line, speed: 1.0, duration: 3}",
            "simulation.noise={position_std: 0, heading_std: 0, slip_std: 0}",
            "simulation.initial_error=[0, 0, 0]",
            f"simulation.terrain={{friction: 1.0, rolling_resistance: {crr}}}",
        )
        tr = simulate(sc, Canudas(0.5), 1, seed=0)
        lag.append(np.median(tr.wheels[5:, 0] - tr.motor[5:, 0]))
    expected = 0.2 * body.weight_per_wheel * body.wheel_radius / mjcf.servo_gain(body)
    assert abs(lag[0]) < 1e-4
    assert_allclose(lag[1], expected * body.wheel_radius, rtol=0.05)


def test_a_patch_of_ice_on_the_path_makes_the_wheels_slip_there():
    _mujoco()
    clean = scenario(SHORT)
    iced = scenario(
        SHORT,
        "simulation.terrain={friction: 1.0, patches: [{region: [-2, 0.6, -2, 2], friction: 0.02}]}",
    )
    a = simulate(clean, Canudas(0.5), 1, seed=0)
    b = simulate(iced, Canudas(0.5), 1, seed=0)
    on_ice = b.pose[:-1, 0, 0] < 0.5  # the samples that start on the patch
    assert on_ice[:5].all()
    assert not on_ice[-5:].any()
    assert np.abs(a.slip).max() < 0.05
    assert np.abs(b.slip[on_ice]).max() > 0.2  # the wheels spin or skid on the ice
    assert np.abs(b.slip[-5:]).max() < 0.05  # and roll again off it


# ------------------------------------------------------------------ the paper config


@pytest.mark.slow
def test_slip_p99_is_below_1e_2_on_a_dry_floor_for_the_smooth_laws(paper_result):
    """|slip| p99 < 0.01 at mu = 1 on the paper config (5 runs of 60 s).  The LTV laws'
    saturating command steps brake and spin their wheels (measured p99 0.047 for
    ltv_unicycle), so they are not held to it."""
    _mujoco()
    sc = scenario()
    laws = {
        "canudas": Canudas(0.5),
        "slip_compensated": SlipCompensated(0.5),
        "adaptive": Adaptive(paper_result.gains, paper_result.vertices, 0.5),
    }
    for name, law in laws.items():
        tr = simulate(sc, law, 5, seed=0)
        p99 = np.percentile(np.abs(tr.slip), 99)
        assert p99 < 0.01, (name, p99)
        assert tr.lateral_skid.max() < 0.01, name


@pytest.mark.slow
def test_mujoco_matches_the_kinematic_plant_at_zero_slip_within_2_percent():
    """rms e_y of canudas and slip_compensated on MuJoCo (mu = 1) against the kinematic plant
    with simulation.slip zero, the design range [0, 0.25] containing it (configs/mujoco.yaml);
    20 runs.  Measured: canudas 0.014384 vs 0.014418 m (-0.24 %), slip_compensated 0.014691
    vs 0.014647 m (+0.30 %)."""
    _mujoco()
    cfg = load_config(MUJOCO_YAML)
    spec = DesignSpec.from_config(cfg)
    physical = build_scenario(cfg, spec)
    kinematic = build_scenario(
        load_config(
            MUJOCO_YAML,
            [
                "simulation.plant=kinematic",
                "simulation.terrain=null",
                "simulation.slip={kind: constant, value: [0.0, 0.0]}",
                "simulation.engine=numpy",
            ],
        ),
        spec,
    )
    spec_m = physical.metric_spec(np.eye(3), np.ones(3))
    for law in (Canudas(0.5), SlipCompensated(0.5)):
        got = per_run_metrics(simulate(physical, law, 20, seed=0), spec_m)["rms_e_y"].mean()
        want = per_run_metrics(simulate(kinematic, law, 20, seed=0), spec_m)["rms_e_y"].mean()
        assert abs(got / want - 1) < 0.02, (law.name, got, want)


# ------------------------------------------------------------------ a model of one's own


def _own_model(tmp_path, **renames):
    """The generated robot's MJCF saved as a file with its names changed."""
    _mujoco()
    text = mjcf.robot_mjcf(Body.derive(0.5), Terrain())
    for old, new in renames.items():
        text = text.replace(f'"{old}"', f'"{new}"')
    path = tmp_path / "robot.xml"
    path.write_text(text)
    return path


OWN_NAMES = {
    "chassis": "base",
    "wheel_right": "rw",
    "wheel_left": "lw",
    "motor_right": "rm",
    "motor_left": "lm",
}


def test_a_model_file_of_ones_own_runs_as_the_generated_one(tmp_path):
    path = _own_model(tmp_path, **OWN_NAMES)
    own = scenario(
        SHORT,
        "robot.wheel_radius=0.1",
        f"simulation.mujoco={{model: {path}, chassis: base, wheel_joints: [rw, lw], "
        "actuators: [rm, lm]}",
    )
    generated = scenario(SHORT)
    a = simulate(own, Canudas(0.5), 2, seed=0)
    b = simulate(generated, Canudas(0.5), 2, seed=0)
    assert_array_equal(a.pose, b.pose)
    assert_array_equal(a.slip, b.slip)


# ------------------------------------------------------------------ bad inputs

CONFIG_ONLY = [  # refused by the config or the prepared experiment, MuJoCo or not
    (["--set", "simulation.mujoco={timestep: 0.001}"], "expected simulation.plant: mujoco"),
    (
        ["--set", "simulation.plant=mujoco", "--set", "simulation.mujoco={timestep: 0}"],
        "simulation.mujoco.timestep: expected greater than 0",
    ),
    (
        ["--set", "simulation.plant=mujoco", "--set", "simulation.mujoco={chassis: base}"],
        "simulation.mujoco.chassis: expected the generated robot's 'chassis'",
    ),
    (
        ["--set", "simulation.plant=mujoco", "--set", "simulation.mujoco={wheel_joints: [a]}"],
        "simulation.mujoco.wheel_joints",
    ),
    (
        ["--set", "simulation.plant=mujoco", "--set", "simulation.mujoco={actuators: [a, '']}"],
        "simulation.mujoco.actuators.1",
    ),
    (
        ["--set", "simulation.plant=mujoco", "--set", "simulation.mujoco={xml: a.xml}"],
        "simulation.mujoco.xml: unknown key",
    ),
    (
        [
            "--set",
            "simulation={plant: mujoco, mujoco: {model: robot.xml}, terrain: {friction: 1}}",
        ],
        "simulation.terrain: simulation.mujoco.model brings its own floor",
    ),
    (
        ["--set", "simulation={plant: mujoco, mujoco: {model: none.xml}}"],
        "robot.wheel_radius: expected the radius of the wheels of simulation.mujoco.model",
    ),
    (
        [
            "--set",
            "simulation={plant: mujoco, mujoco: {model: none.xml}}",
            "--set",
            "robot.wheel_radius=0.1",
        ],
        "simulation.mujoco.model: ",
    ),
    (
        [
            "--set",
            "simulation={plant: mujoco, mujoco: {model: robot.xml}}",
            "--set",
            "robot={wheel_base: 0.5, max_wheel_speed: 2.5, wheel_radius: 0.1, mass: 20}",
        ],
        "robot.mass: simulation.mujoco.model has its own bodies and motors",
    ),
]

WITH_MUJOCO = [  # refused when the robot is built (before any run)
    (["--set", "simulation.mujoco.timestep=0.003"], "simulation.mujoco.timestep: expected a step"),
    (["--set", "simulation.mujoco.model=garbage.xml"], "not a model MuJoCo compiles"),
    (
        ["--set", "simulation.mujoco.chassis=nobody"],
        "simulation.mujoco.chassis: expected the name of a body of the model; found 'nobody'",
    ),
    (
        ["--set", "simulation.mujoco.chassis=rw"],
        "simulation.mujoco.chassis: expected a body with a free joint; found 'rw'",
    ),
    (
        ["--set", "simulation.mujoco.wheel_joints=[rw, base]"],
        "simulation.mujoco.wheel_joints: expected a hinge joint; found 'base'",
    ),
    (
        ["--set", "simulation.mujoco.wheel_joints=[rw, nope]"],
        "simulation.mujoco.wheel_joints: expected the name of a joint of the model",
    ),
    (
        ["--set", "simulation.mujoco.actuators=[lm, rm]"],
        "simulation.mujoco.actuators: expected the actuator of the wheel joint 'rw'",
    ),
    (
        ["--set", "simulation.mujoco.actuators=[rm, nope]"],
        "simulation.mujoco.actuators: expected the name of a actuator",
    ),
    (
        ["--set", "simulation.model_error.wheel_base=0.1"],
        "simulation.model_error.wheel_base: the wheel base of simulation.mujoco.model",
    ),
]


def _compare(*extra):
    return ["compare", "paper.yaml", "--runs", "1", "--no-plots", "--out", "o", *extra]


@pytest.fixture
def bad_workdir(workdir):
    import shutil

    shutil.copy(PAPER_YAML, workdir / "paper.yaml")
    (workdir / "robot.xml").write_text(
        mjcf.robot_mjcf(Body.derive(0.5), Terrain()).replace('"chassis"', '"base"')
    )
    (workdir / "garbage.xml").write_text("<mujoco><worldbody><body></mujoco>")
    text = (workdir / "robot.xml").read_text()
    for old, new in OWN_NAMES.items():
        text = text.replace(f'"{old}"', f'"{new}"')
    (workdir / "own.xml").write_text(text)
    return workdir


def _own_config(workdir):
    data = yaml.safe_load(PAPER_YAML.read_text())
    data["robot"]["wheel_radius"] = 0.1
    data["simulation"]["plant"] = "mujoco"
    data["simulation"]["mujoco"] = {
        "model": "own.xml",
        "chassis": "base",
        "wheel_joints": ["rw", "lw"],
        "actuators": ["rm", "lm"],
    }
    (workdir / "own.yaml").write_text(yaml.safe_dump(data))


@pytest.mark.bad_input
@pytest.mark.parametrize(("argv", "needle"), CONFIG_ONLY, ids=[c[1][:40] for c in CONFIG_ONLY])
def test_a_bad_mujoco_key_is_one_line_exit_2_and_nothing_written(bad_workdir, capsys, argv, needle):
    from ...cli.test_reliability import _check

    _check(bad_workdir, capsys, _compare(*argv), 2, needle)


@pytest.mark.bad_input
@pytest.mark.parametrize(("argv", "needle"), WITH_MUJOCO, ids=[c[1][:40] for c in WITH_MUJOCO])
def test_a_bad_model_is_one_line_exit_2_and_nothing_written(bad_workdir, capsys, argv, needle):
    from ...cli.test_reliability import _check

    _mujoco()
    _own_config(bad_workdir)
    args = ["compare", "own.yaml", "--runs", "1", "--no-plots", "--out", "o", *argv]
    _check(bad_workdir, capsys, args, 2, needle)


@pytest.mark.bad_input
def test_without_the_extra_the_mujoco_plant_says_how_to_install_it(workdir):
    """MuJoCo hidden from a child process (``sys.modules['mujoco'] = None``): one line
    naming the extra, exit 2, nothing written."""
    import shutil

    from ...cli.test_reliability import tree

    shutil.copy(PAPER_YAML, workdir / "paper.yaml")
    before = tree(workdir)
    code = (
        "import sys; sys.modules['mujoco'] = None; from slipbench.cli import main; "
        "sys.exit(main(sys.argv[1:]))"
    )
    argv = _compare("--set", "simulation.plant=mujoco")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # this checkout's slipbench
    proc = run_child([sys.executable, "-c", code, *argv], cwd=workdir, timeout=120, env=env)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1, proc.stderr
    assert "pip install 'slipbench[physics]'" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert tree(workdir) == before
