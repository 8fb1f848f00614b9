"""The traction-limited kinematic plant (issue 32, item 4): creep and spin, the motor's stall,
the sideways skid, its reduction to the kinematic plant, and the closed loop on it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import slipbench
from slipbench.closedloop import plant as kinematic
from slipbench.closedloop.controllers import make_controller
from slipbench.closedloop.controllers.base import ControllerContext
from slipbench.closedloop.metrics import per_run_metrics
from slipbench.closedloop.plant import PlantModel
from slipbench.closedloop.plants import traction
from slipbench.closedloop.plants.body import GRAVITY, Body, Physics, Terrain
from slipbench.closedloop.simulate import run_noise, simulate
from slipbench.design import model
from slipbench.experiments.prepare import prepare, substeps_of

from ...conftest import PAPER_YAML

B, T = 0.5, 0.1  # the paper robot's wheel base [m] and sample time [s]


def _advance(plant, state, target, sample_time, substeps, lag):
    """``(state, slip, skid)`` of one sample of the traction plant."""
    out = traction.advance_sample(plant, state, target, sample_time, substeps, lag)
    return out.state, out.slip, out.skid


def _plant(friction=1.0, rolling=0.0, torque=None, patches=()):
    """The traction plant of the paper robot (20.2 kg, r 0.1 m) on a floor."""
    terrain = Terrain(
        friction=friction,
        rolling_resistance=rolling,
        patches=np.array([p[0] for p in patches], dtype=float).reshape(-1, 4),
        patch_friction=np.array([p[1] for p in patches], dtype=float),
        patch_rolling_resistance=np.array([p[2] for p in patches], dtype=float),
    )
    body = Body.derive(B, wheel_torque=torque)
    return traction.Traction.of(Physics("traction", body, terrain), B, np.ones(2))


def _straight(speed, runs=1):
    """``runs`` robots at the origin heading along x, moving at ``speed`` [m/s]."""
    return traction.start(np.zeros(3), np.array([speed, speed]), runs)


def _samples(plant, state, target, samples, substeps=20, lag=None):
    """``samples`` samples of a constant motor target (n, 2): the last state, and the
    measured slip (samples, n, 2) and skid (samples, n) of each."""
    slips, skids = [], []
    for _ in range(samples):
        state, slip, skid = _advance(plant, state, target, T, substeps, lag)
        slips.append(slip)
        skids.append(skid)
    return state, np.array(slips), np.array(skids)


# ------------------------------------------------------------------------ longitudinal


def test_a_wheel_creeps_below_the_traction_limit_its_ground_speed_is_its_rim_speed():
    # a 0.02 m/s step needs 0.02 / 5 ms = 4 m/s^2 < mu g = 9.81 m/s^2 (and < the motor's
    # 0.6 g): every sub-step grips, the slip is exactly 0
    plant = _plant(friction=1.0)
    state, slip, skid = _samples(plant, _straight(1.0), np.array([[1.02, 1.02]]), 5)
    assert_array_equal(slip, 0.0)
    assert_array_equal(skid, 0.0)
    assert_array_equal(state.ground, [[1.02, 1.02]])
    assert_allclose(state.pose[0], [0.5 * 1.02, 0.0, 0.0], rtol=1e-12, atol=1e-15)


def test_a_wheel_spins_above_the_traction_limit_and_accelerates_at_mu_g():
    # mu 0.1: the friction (0.1 N) binds before the motor (0.6 N); a step from 0.5 to 1.5 m/s
    mu, h = 0.1, T / 20
    plant = _plant(friction=mu)
    state, slip, skid = _samples(plant, _straight(0.5), np.array([[1.5, 1.5]]), 1)
    # the ground speed rises by mu g per second, sub-step by sub-step
    assert_allclose(state.ground, [[0.5 + mu * GRAVITY * T] * 2], rtol=1e-12)
    ground = sum((0.5 + j * mu * GRAVITY * h) * h for j in range(1, 21))
    assert_allclose(slip[0], [[1.0 - ground / (1.5 * T)] * 2], rtol=1e-12)
    assert slip.min() > 0.5  # it spins: 1 - 0.055 m / 0.15 m
    assert_array_equal(skid, 0.0)  # straight on: no lateral demand
    # the rim keeps its speed (the motor delivers it: it spins freely on the floor)
    assert_array_equal(state.motor, [[1.5, 1.5]])


def test_a_braking_wheel_skids_its_slip_is_negative():
    mu = 0.1
    plant = _plant(friction=mu)
    state, slip, _ = _samples(plant, _straight(1.5), np.array([[0.5, 0.5]]), 1)
    assert_allclose(state.ground, [[1.5 - mu * GRAVITY * T] * 2], rtol=1e-12)
    assert slip.max() < -1.0  # the ground goes ~2.9 times the rim's distance


def test_the_motor_stalls_when_it_binds_before_the_floor_and_the_wheel_does_not_slip():
    # mu 1 grips up to 1 g; the derived motor gives 0.3 m g r per wheel, i.e. 0.6 g: a big
    # step accelerates at 0.6 g with the rim turning with the ground (no slip)
    plant = _plant(friction=1.0)
    assert_allclose(plant.motor_force, 0.3 * 20.2 * GRAVITY, rtol=1e-12)
    state, slip, _ = _samples(plant, _straight(0.5), np.array([[1.5, 1.5]]), 1)
    assert_allclose(state.ground, [[0.5 + 0.6 * GRAVITY * T] * 2], rtol=1e-12)
    assert_allclose(slip, 0.0, atol=1e-12)
    assert_array_equal(state.motor, state.ground)  # the motor's rim speed is the ground's


def test_rolling_resistance_stops_a_coasting_robot_and_never_reverses_it():
    # the rim still (target 0): no rolling resistance, the friction brakes it at mu g
    crr = 0.2
    coasting = _plant(friction=0.05, rolling=crr)
    state, _, _ = _samples(coasting, _straight(0.2), np.zeros((1, 2)), 1)
    assert_allclose(state.ground, [[0.2 - 0.05 * GRAVITY * T] * 2], rtol=1e-12)
    # the rim turning (0.1 m/s) on a floor whose friction cannot beat the drag (mu < c_rr):
    # the net force is (mu - c_rr) N backwards, until the ground speed is 0, where it stays
    state, slip, _ = _samples(coasting, _straight(0.2), np.full((1, 2), 0.1), 3)
    assert_array_equal(state.ground, 0.0)
    assert slip[-1].min() == 1.0  # the wheel turns on the spot


# ----------------------------------------------------------------------------- lateral


def _turning(speed, rate, runs=1):
    """Robots in a steady turn: forward ``speed`` [m/s], yaw ``rate`` [rad/s]."""
    wheels = np.array([speed + 0.5 * B * rate, speed - 0.5 * B * rate])
    return traction.start(np.zeros(3), wheels, runs), wheels[None, :]


def test_a_turn_within_mu_g_holds_its_path_one_beyond_it_skids_sideways():
    # v = 1 m/s, omega = 2 rad/s: a centripetal demand of 2 m/s^2 = 0.2 g
    state, wheels = _turning(1.0, 2.0)
    held, slip, skid = _samples(_plant(friction=0.3), state, wheels, 5)
    assert_array_equal(skid, 0.0)
    assert_array_equal(slip, 0.0)
    assert_array_equal(held.lateral, 0.0)
    kin = np.zeros(3)
    for _ in range(5 * 20):
        kin = model.zoh_step(kin, wheels[0], np.zeros(2), B, T / 20)
    assert_allclose(held.pose[0], kin, rtol=1e-12, atol=1e-15)  # the kinematic arc
    mu = 0.1
    skidded, _, skid = _samples(_plant(friction=mu), state, wheels, 5)
    assert skid.min() > 0.0
    assert skidded.lateral[0] < 0.0  # a left turn slides out to the right
    # its path is wider than the kinematic circle (radius 0.5 m around (0, 0.5))
    assert np.hypot(skidded.pose[0, 0], skidded.pose[0, 1] - 0.5) > 0.5 + 1e-3


def test_the_lateral_force_is_bounded_by_the_friction_circle():
    # one sub-step of the whole sample from the steady turn: no thrust is needed, so each
    # wheel's circle is all lateral, mu m g in all: w = T (mu g - v omega)
    mu = 0.1
    state, wheels = _turning(1.0, 2.0)
    after, _, skid = _advance(_plant(friction=mu), state, wheels, T, 1, None)
    assert_allclose(after.lateral, [T * (mu * GRAVITY - 2.0)], rtol=1e-12)
    assert_allclose(skid, np.abs(after.lateral), rtol=1e-12)


def test_a_spinning_wheel_keeps_the_lateral_grip_of_its_demands_direction():
    # both rims step up by 1 m/s in the same turn: each wheel's demand (thrust, lateral share)
    # is scaled radially onto its circle (per unit mass: the thrust 0.5 / T for the step, the
    # share 0.5 r u of the rims' path, the circle mu g / 2)
    mu = 0.1
    state, wheels = _turning(1.0, 2.0)
    spun, _, _ = _advance(_plant(friction=mu), state, wheels + 1.0, T, 1, None)
    rims = wheels[0] + 1.0
    need, share = 0.5 / T, 0.5 * (rims[0] - rims[1]) / B * rims.mean()
    scale = 0.5 * mu * GRAVITY / np.hypot(need, share)
    ground = wheels[0] + T * 2.0 * need * scale  # both wheels spin alike
    assert_allclose(spun.ground[0], ground, rtol=1e-12)
    yaw, u = (ground[0] - ground[1]) / B, ground.mean()
    assert_allclose(spun.lateral, [T * (2.0 * share * scale - yaw * u)], rtol=1e-12)
    # it skids faster than the steady turn (less lateral grip), but has some (not none)
    steady, _, _ = _advance(_plant(friction=mu), state, wheels, T, 1, None)
    assert spun.lateral[0] < steady.lateral[0]
    assert spun.lateral[0] > -T * yaw * u


def test_on_a_frictionless_floor_the_body_keeps_its_world_velocity_and_its_yaw_rate():
    # no force at all (mu ~ 0): the body-frame velocity turns against the yaw (the Coriolis
    # terms r w and -r u), so the axle's centre goes straight on at 1 m/s while it spins
    state, wheels = _turning(1.0, 2.0)
    free, _, skid = _samples(_plant(friction=1e-12), state, wheels, 10, substeps=200)
    assert_allclose(free.pose[0], [1.0, 0.0, 2.0], atol=3e-3)
    assert_allclose(free.ground[0, 0] - free.ground[0, 1], 2.0 * B, rtol=1e-9)  # the yaw
    speed = np.hypot(0.5 * free.ground.sum(), free.lateral[0])
    assert_allclose(speed, 1.0, rtol=1e-3)
    assert skid[-1, 0] > 0.5  # it slides sideways most of the time


def test_the_floor_under_each_wheel_comes_from_its_patch():
    # a patch of ice under the right wheel only (the right wheel is at y = -b/2)
    plant = _plant(friction=1.0, patches=[([-1.0, 10.0, -1.0, -0.1], 0.1, 0.0)])
    mu, crr = plant.floor(np.zeros((1, 3)))
    assert_array_equal(mu, [[0.1, 1.0]])
    assert_array_equal(crr, [[0.0, 0.0]])
    _, slip, _ = _samples(plant, _straight(0.5), np.array([[1.5, 1.5]]), 1)
    assert slip[0, 0, 0] > 0.5  # the right wheel spins on the ice
    assert slip[0, 0, 1] == 0.0  # the left one only stalls its motor


# ------------------------------------------------------------------- the kinematic plant

#: A floor and a motor no demand reaches: every wheel grips.
GRIP = {"friction": 1e6}
STRONG = 1e9  # N m


@pytest.mark.parametrize("substeps", [1, 7])
@pytest.mark.parametrize("tau", [0.0, 0.15])
def test_with_mu_large_and_no_rolling_resistance_it_is_the_kinematic_plant_bit_for_bit(
    substeps, tau
):
    pl = PlantModel.of(motor_time_constant=tau, substeps=substeps)
    lag = pl.lag(T) if pl.lags else None
    rng = np.random.default_rng(4)
    n = 64
    pose = rng.uniform(-3.0, 3.0, (n, 3))
    motor = rng.uniform(0.0, 2.5, (n, 2))
    target = rng.uniform(0.0, 2.5, (n, 2))
    plant = _plant(friction=GRIP["friction"], torque=STRONG)
    state = traction.Motion(pose, motor.copy(), np.zeros(n), motor)
    after, slip, skid = _advance(plant, state, target, T, substeps, lag)
    want_pose, want_motor = kinematic.advance(
        pose, target, motor, np.zeros((n, 2)), B, T, substeps, lag
    )
    # tolerance 0: the same arithmetic, operation for operation
    assert_array_equal(after.pose, want_pose)
    assert_array_equal(after.motor, want_motor)
    assert_array_equal(slip, 0.0)
    assert_array_equal(skid, 0.0)


@pytest.fixture(scope="module")
def gains(paper_synth):
    return paper_synth


def _loop(gains, overrides, name="adaptive", runs=6, engine="compiled", seed=5):
    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 10.0, **overrides})
    prep = prepare(cfg, [name])
    sc = dataclasses.replace(prep.scenario, engine=engine)
    ctrl = make_controller(name, prep.controllers[name], ControllerContext.from_gains(gains))
    metric_spec = sc.metric_spec(gains.P, prep.spec.error_max)
    return sc, ctrl, metric_spec


ON_GRIP = {
    "simulation.plant": "traction",
    "simulation.terrain": GRIP,
    "robot.wheel_torque": STRONG,
}
TRACES = ("pose", "e_true", "e_meas", "slip_est", "u", "cmd", "wheels", "motor")


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_the_closed_loop_on_grip_is_the_kinematic_loop_at_zero_slip(gains, engine):
    sc, ctrl, metric_spec = _loop(
        gains, {**ON_GRIP, "robot.motor_time_constant": 0.1}, engine=engine
    )
    tr = simulate(sc, ctrl, 6, 5, metric_spec=metric_spec)
    # the same scenario on the kinematic plant, its true slip 0 (outside the paper's design
    # range: the estimate is clipped into it alike), the same sub-steps
    zero = dataclasses.replace(sc, physics=None, slip=np.zeros((sc.steps, 2)))
    kin = simulate(zero, ctrl, 6, 5, metric_spec=metric_spec)
    assert tr.engine == kin.engine == engine
    for f in TRACES:  # tolerance 0: bit for bit
        assert_array_equal(getattr(tr, f), getattr(kin, f), err_msg=f)
    assert_array_equal(tr.slip, 0.0)
    assert_array_equal(tr.lateral_skid, 0.0)
    assert_array_equal(tr.slip_clipped, kin.slip_clipped)
    assert_array_equal(tr.sums.values, kin.sums.values)
    # every measured slip (0) is outside the paper's range [0.1, 0.3]
    assert_array_equal(tr.slip_outside, 2 * sc.steps)
    assert_array_equal(tr.sums.physics, [[2.0 * sc.steps, 0.0]] * 6)


# ---------------------------------------------------------------------- the closed loop


def test_the_engines_agree_on_a_floor_where_wheels_spin_and_skid(gains):
    over = {
        "simulation.plant": "traction",
        "simulation.terrain": {
            "friction": 0.3,
            "rolling_resistance": 0.02,
            "patches": [{"region": [2.0, 6.0, -2.0, 8.0], "friction": 0.15}],
        },
    }
    sc, ctrl, metric_spec = _loop(gains, over, name="canudas")
    noise = run_noise(5, 6, sc.steps)
    ref = simulate(
        dataclasses.replace(sc, engine="numpy"), ctrl, 6, 5, noise=noise, metric_spec=metric_spec
    )
    comp = simulate(
        sc, ctrl, 6, 5, metric_spec=metric_spec
    )  # the kernel's own noise: the same numbers
    assert (ref.engine, comp.engine) == ("numpy", "compiled")
    assert np.nanmax(ref.slip) > 0.05  # it does spin
    assert np.nanmax(ref.lateral_skid) > 0.05  # and skid
    for f in (*TRACES, "slip", "lateral_skid"):
        assert_allclose(getattr(comp, f), getattr(ref, f), rtol=1e-12, atol=1e-12, err_msg=f)
    assert_array_equal(comp.slip_outside, ref.slip_outside)
    assert_array_equal(comp.slip_clipped, ref.slip_clipped)
    assert_allclose(comp.sums.physics, ref.sums.physics, rtol=1e-12)


def test_the_estimate_is_the_slip_measured_over_the_previous_sample_plus_the_noise(gains):
    over = {"simulation.plant": "traction", "simulation.terrain": {"friction": 0.3}}
    sc, ctrl, metric_spec = _loop(gains, {**over, "simulation.noise.slip_std": 0.0})
    tr = simulate(sc, ctrl, 3, 5, metric_spec=metric_spec)
    assert tr.engine == "compiled"  # its sums are streamed, not computed from the traces
    lo, hi = sc.slip_bounds
    assert_array_equal(tr.slip_est[0], lo)  # 0 at k = 0, clipped up to i^m
    assert_array_equal(tr.slip_est[1:], np.clip(tr.slip[:-1], lo, hi))
    # the slip error it streams is against the slip of its own sample, measured after it
    err = np.abs(tr.slip_est - tr.slip).max(axis=(0, 2))
    assert_allclose(per_run_metrics(tr, metric_spec)["slip_error_max"], err, rtol=1e-15)


def test_the_slip_process_is_not_used_by_the_traction_plant(gains):
    over = {"simulation.plant": "traction", "simulation.terrain": {"friction": 0.3}}
    walk = {"simulation.slip": {"kind": "random_walk", "start": [0.2, 0.2], "step_std": 0.05}}
    a = simulate(*_loop(gains, over)[:2], 4, 5)
    b = simulate(*_loop(gains, {**over, **walk})[:2], 4, 5)
    for f in (*TRACES, "slip", "lateral_skid"):
        assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


def test_the_paper_loop_on_mu_1_creeps_and_on_mu_0_1_spins_and_skids(gains):
    on = {"simulation.plant": "traction"}
    sc, ctrl, metric_spec = _loop(gains, {**on, "simulation.terrain": {"friction": 1.0}})
    dry = simulate(sc, ctrl, 6, 5, metric_spec=metric_spec)
    assert np.percentile(np.abs(dry.slip), 99) < 0.01
    assert np.nanmax(dry.lateral_skid) < 1e-3
    sc, ctrl, metric_spec = _loop(gains, {**on, "simulation.terrain": {"friction": 0.1}})
    ice = simulate(sc, ctrl, 6, 5, metric_spec=metric_spec)
    m = per_run_metrics(ice, metric_spec)
    # the paper's turns ask for up to 0.21 g: on ice the robot slides
    assert m["lateral_skid_max"].min() > 0.1
    assert m["slip_outside_range_fraction"].min() > 0.3


def test_the_default_sub_steps_of_the_traction_plant_and_a_given_number_wins():
    on = slipbench.load_config(PAPER_YAML, {"simulation.plant": "traction"})
    given = slipbench.load_config(
        PAPER_YAML, {"simulation.plant": "traction", "simulation.substeps": 3}
    )
    assert prepare(on).scenario.plant.substeps == traction.TRACTION_SUBSTEPS == 20
    assert prepare(given).scenario.plant.substeps == 3
    assert prepare(slipbench.load_config(PAPER_YAML)).scenario.plant.substeps == 1
    # margins' plants keep them (substeps_of: None lets PlantModel.of pick 1, or 4 with lag)
    assert substeps_of(on) == 20
    assert substeps_of(given) == 3
    assert substeps_of(slipbench.load_config(PAPER_YAML)) is None


def test_the_measured_slip_is_zero_where_the_rim_hardly_turns():
    slip = traction.measured_slip(np.array([1e-10, 0.05, -0.01]), np.array([5e-10, 0.1, 0.0]))
    assert_array_equal(slip, [0.0, 0.5, 0.0])
