"""The closed loop against MuJoCo: a rigid-body robot whose slip comes from contact friction.

``simulation.plant: mujoco`` (the optional extra ``pip install 'slipbench[physics]'``).  The
robot is the MJCF of :mod:`slipbench.closedloop.plants.mjcf` (or the user's own file,
``simulation.mujoco.model``); every Monte Carlo run is one MuJoCo state, and all of them are
advanced together by :func:`mujoco.rollout.Rollout.rollout`, one call per sample (the command
held, ``T_m / h`` physics steps of ``h = simulation.mujoco.timestep``); the controllers are the
project's own batched laws, called once per sample for every run.  The compiled kernel is not
used for this plant (``Traces.engine`` is ``"mujoco"``).

Per sample ``k`` (the kinematic loop's order, :mod:`slipbench.closedloop.simulate`):

1. measure: the pose (the axle centre and the chassis heading) plus the position noise;
2. estimate slip: the slip *measured* over sample ``k - 1`` (0 at ``k = 0``: an oracle sensor
   knows no more), plus the config's noise exactly as the kinematic loop adds it,
   ``clip(i + clip(noise, -bound, bound), design.slip)`` (the second clip counted in
   ``slip_clipped``); with a slip estimator (``simulation.estimator: ekf | interval``) the
   clipped estimate of the slip of sample ``k - 1`` from the robot's own sensors instead
   (:mod:`slipbench.closedloop.estimators.sensing`), with its bound in ``Traces.slip_bound``;
   after step 6 the sensors measure sample ``k``: the encoders count each wheel joint's
   angle (times r, over the radius scale), the gyro sees the heading's change, the speed
   source the hubs' mean ground distance along the heading;
3. command: ``controller(e, ref_k, i_est)``;
4. the plant's imperfections of :mod:`slipbench.closedloop.plant` that make sense before the
   physics, in its order: the delay, the ramp, the saturation to ``[0, v^M]``, the radius scale
   ``1 + eps`` (the servo is asked for ``(1 + eps) w / r`` rad/s on a wheel of radius ``r``:
   a wheel that turns faster than the law believes, as a larger wheel would), and the motor lag
   (the servo's target follows the first-order lag, its exact mean over each physics step).
   The wheel base error builds the generated robot with ``(1 + eps_b) b``; the laws and the
   reference keep the design's b.  ``simulation.substeps`` is not used (the physics step is);
5. physics: ``T_m / h`` steps of MuJoCo with each wheel's servo target held (or lagging),
   and, on a terrain with rolling resistance, the torque :func:`rolling_torque` against each
   wheel's rolling (``c_rr N r`` from the ``c_rr`` under its hub at the sample's start);
6. measure the sample: for each wheel, **slip** ``i = 1 - g / (r dphi)`` with ``g`` the ground
   distance of the wheel's contact point (under its hub) along the wheel's heading over the
   sample, summed over the physics steps, and ``r dphi`` the rim distance (the wheel joint's
   angle change times r).  Where the rim distance is below :data:`MIN_RIM_DISTANCE` (1e-9 m)
   the slip is undefined and recorded as 0.  **Lateral skid**: the mean absolute speed of the
   axle centre along the chassis' y axis over the sample, ``sum_j |dp_j . y_j| / T_m``.

``Traces.slip`` holds the measured slip, ``Traces.motor`` the wheels' rim speeds ``r dphi/dt``
at the end of each sample (MuJoCo's, not a model's), ``Traces.lateral_skid`` the skid and
``Traces.slip_outside`` the (step, wheel) measured slips outside ``design.slip``.
``simulation.slip`` (the prescribed slip process) is not used.  The divergence rule, the NaN
after a stop, the reference pose and the initial error are the kinematic loop's (the robot
starts at :func:`~slipbench.closedloop.simulate.initial_pose`, its wheels and chassis moving
with the reference, no slip, settled on its tyres).

``mujoco.rollout`` against a plain ``mj_step`` loop
    Each rollout call starts the constraint solver cold (MuJoCo's rollout sets
    ``qacc_warmstart`` to zero; a step loop carries it over), so the two agree to the solver's
    tolerance, not bit for bit: the closed loop's poses measured 6.5e-12 m apart over a 60 s
    paper run (tests/closedloop/plants/test_mujoco.py holds them to 1e-9 m).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.estimators import sensing
from slipbench.closedloop.plants import mjcf
from slipbench.closedloop.plants.body import Physics
from slipbench.closedloop.scenario import Scenario
from slipbench.closedloop.sensors import sensor_noise
from slipbench.closedloop.traces import MetricSpec, Traces, first_runs, within_limit
from slipbench.design import model as kinematics
from slipbench.errors import ConfigError

__all__ = [
    "ENGINE",
    "INSTALL_HINT",
    "MIN_RIM_DISTANCE",
    "SETTLE_TIME",
    "MujocoRobot",
    "SampleMotion",
    "build_robot",
    "check_scenario",
    "closed_loop",
    "load_mujoco",
    "measure_sample",
    "rolling_torque",
    "sample_motion",
]

#: ``Traces.engine`` of this plant.
ENGINE = "mujoco"
#: How to install the optional extra (said when ``import mujoco`` fails).
INSTALL_HINT = "pip install 'slipbench[physics]'"
#: A wheel whose rim distance over a sample is below this [m] has no defined slip (recorded 0).
MIN_RIM_DISTANCE = 1e-9
#: Seconds the robot rests on its tyres (servos holding the wheels) before its initial state
#: is taken: the tyres' and casters' contact settles (soft contacts penetrate a little).
SETTLE_TIME = 0.5


def load_mujoco():
    """The ``mujoco`` module with its ``rollout``; a one-line :class:`ConfigError` naming
    :data:`INSTALL_HINT` when it is not installed."""
    try:
        import mujoco
        from mujoco import rollout  # noqa: F401  (a submodule: imported for mujoco.rollout)
    except ImportError:
        msg = (
            f"simulation.plant: mujoco needs MuJoCo, which is not installed: {INSTALL_HINT} "
            "(the optional extra 'physics')"
        )
        raise ConfigError(msg) from None
    return mujoco


@dataclass(frozen=True, eq=False)
class MujocoRobot:
    """A compiled MuJoCo robot and where the closed loop reads and drives it.

    Attributes
    ----------
    model : mujoco.MjModel
        The compiled model (its ``opt.timestep`` is the physics step).
    substeps : int
        Physics steps per sample, ``T_m / h``.
    wheel_radius : float
        r [m] of the rim distance and of the servo targets.
    wheel_base : float
        The plant's b [m] (the generated robot's; the hubs' distance for a user's model).
    chassis_body : int
        The chassis' body index.
    chassis_qpos : int
        Index of the chassis' free joint in ``qpos`` (position, then quaternion w x y z).
    chassis_dof : int
        Index of its first degree of freedom in ``qvel`` (linear velocity in the world frame,
        then angular velocity in the body frame).
    wheel_qpos, wheel_dof : (2,) int arrays
        The wheel joints' angle and speed indices, right then left.
    actuators : (2,) int array
        The wheels' servo indices in ``ctrl``, right then left.
    hubs : (2, 3) array
        The wheel hubs (the wheel joints' anchors) in the chassis frame [m].
    axles : (2, 3) array
        The wheel joints' unit axes in the chassis frame.
    rest_qpos : (nq,) array
        The settled configuration: the chassis at rest on its tyres, where the model put it.
    """

    model: object
    substeps: int
    wheel_radius: float
    wheel_base: float
    chassis_body: int
    chassis_qpos: int
    chassis_dof: int
    wheel_qpos: NDArray
    wheel_dof: NDArray
    actuators: NDArray
    hubs: NDArray
    axles: NDArray
    rest_qpos: NDArray

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def state_size(self) -> int:
        mujoco = load_mujoco()
        return int(mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_FULLPHYSICS))


def _name_of(kind: str, key: str, name: str, model, obj) -> int:
    mujoco = load_mujoco()
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        msg = f"simulation.mujoco.{key}: expected the name of a {kind} of the model; found {name!r}"
        raise ConfigError(msg)
    return int(i)


def _compile(physics: Physics, extent, wheel_base_error: float):
    """The model (generated, or the user's file) with the chosen physics step."""
    mujoco = load_mujoco()
    opts = physics.options
    path = opts.get("model")
    if path is None:
        body = physics.body
        if wheel_base_error:
            body = replace(body, wheel_base=(1.0 + wheel_base_error) * body.wheel_base)
        step = opts.get("timestep") or mjcf.DEFAULT_TIMESTEP
        xml = mjcf.robot_mjcf(body, physics.terrain, timestep=step, extent=extent)
        return mujoco.MjModel.from_xml_string(xml)
    if wheel_base_error:
        msg = (
            "simulation.model_error.wheel_base: the wheel base of simulation.mujoco.model is "
            "the model's own; expected 0 with a model file, found "
            f"{wheel_base_error:g}"
        )
        raise ConfigError(msg)
    try:
        model = mujoco.MjModel.from_xml_path(str(Path(path)))
    except ValueError as exc:  # MuJoCo's compile and read errors
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        msg = f"simulation.mujoco.model: {path}: not a model MuJoCo compiles ({first})"
        raise ConfigError(msg) from None
    if opts.get("timestep"):
        model.opt.timestep = float(opts["timestep"])
    return model


def build_robot(
    physics: Physics,
    sample_time: float,
    *,
    extent=None,
    wheel_base_error: float = 0.0,
) -> MujocoRobot:
    """Compile the robot of ``physics`` and settle it on its tyres.

    Parameters
    ----------
    physics : Physics
        ``kind`` mujoco; ``options`` are ``simulation.mujoco``'s (``timestep``, ``model``,
        ``chassis``, ``wheel_joints``, ``actuators``).
    sample_time : float
        T_m [s]; it must be a whole number of physics steps.
    extent : (x_lo, x_hi, y_lo, y_hi), optional
        The floor's region when the terrain has patches (:func:`floor_extent`).
    wheel_base_error : float
        eps_b of ``simulation.model_error.wheel_base`` (the generated robot only).

    Raises
    ------
    ConfigError
        MuJoCo missing, a model file that does not compile, a name not in the model or of the
        wrong kind, or a step that does not divide T_m (one line, naming the key).
    """
    mujoco = load_mujoco()
    model = _compile(physics, extent, wheel_base_error)
    opts = physics.options
    h = float(model.opt.timestep)
    substeps = round(sample_time / h)
    if substeps < 1 or abs(substeps * h - sample_time) > 1e-9 * sample_time:
        msg = (
            f"simulation.mujoco.timestep: expected a step that divides sample_time "
            f"{sample_time:g} s into a whole number of steps; found {h:g} s"
        )
        raise ConfigError(msg)
    obj = mujoco.mjtObj
    chassis = _name_of("body", "chassis", opts.get("chassis", mjcf.CHASSIS), model, obj.mjOBJ_BODY)
    free = [
        j
        for j in range(model.njnt)
        if model.jnt_bodyid[j] == chassis and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
    ]
    if not free:
        name = opts.get("chassis", mjcf.CHASSIS)
        msg = f"simulation.mujoco.chassis: expected a body with a free joint; found {name!r}"
        raise ConfigError(msg)
    joints = [
        _name_of("joint", "wheel_joints", name, model, obj.mjOBJ_JOINT)
        for name in opts.get("wheel_joints", mjcf.WHEEL_JOINTS)
    ]
    for j, name in zip(joints, opts.get("wheel_joints", mjcf.WHEEL_JOINTS), strict=True):
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            msg = f"simulation.mujoco.wheel_joints: expected a hinge joint; found {name!r}"
            raise ConfigError(msg)
    acts = [
        _name_of("actuator", "actuators", name, model, obj.mjOBJ_ACTUATOR)
        for name in opts.get("actuators", mjcf.ACTUATORS)
    ]
    for a, j, name in zip(acts, joints, opts.get("actuators", mjcf.ACTUATORS), strict=True):
        on_joint = model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        if not on_joint or model.actuator_trnid[a, 0] != j:
            msg = (
                "simulation.mujoco.actuators: expected the actuator of the wheel joint "
                f"{mujoco.mj_id2name(model, obj.mjOBJ_JOINT, j)!r} (same order); found {name!r}"
            )
            raise ConfigError(msg)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for _ in range(round(SETTLE_TIME / h)):  # servos at 0 rad/s hold the wheels
        mujoco.mj_step(model, data)
    mujoco.mj_kinematics(model, data)
    R = data.xmat[chassis].reshape(3, 3)
    hubs = np.array([R.T @ (data.xanchor[j] - data.xpos[chassis]) for j in joints])
    axles = np.array([R.T @ data.xaxis[j] for j in joints])
    return MujocoRobot(
        model=model,
        substeps=int(substeps),
        wheel_radius=float(physics.body.wheel_radius),
        wheel_base=float(np.linalg.norm(hubs[0] - hubs[1])),
        chassis_body=chassis,
        chassis_qpos=int(model.jnt_qposadr[free[0]]),
        chassis_dof=int(model.jnt_dofadr[free[0]]),
        wheel_qpos=np.array([model.jnt_qposadr[j] for j in joints]),
        wheel_dof=np.array([model.jnt_dofadr[j] for j in joints]),
        actuators=np.array(acts),
        hubs=hubs,
        axles=axles / np.linalg.norm(axles, axis=1, keepdims=True),
        rest_qpos=data.qpos.copy(),
    )


def floor_extent(sc: Scenario) -> tuple[float, float, float, float]:
    """The region [m] the floor must cover: the reference poses and the patches, widened by
    the divergence limit (a run farther from its reference is stopped) and 1 m more."""
    xy = np.asarray(sc.ref_poses)[:, :2]
    pad = float(sc.divergence_limit) + 1.0 + 2.0 * sc.physics.body.caster_offset
    p = np.asarray(sc.physics.terrain.patches, dtype=float).reshape(-1, 4)
    x_lo = min(float(xy[:, 0].min()) - pad, *p[:, 0].tolist())
    x_hi = max(float(xy[:, 0].max()) + pad, *p[:, 1].tolist())
    y_lo = min(float(xy[:, 1].min()) - pad, *p[:, 2].tolist())
    y_hi = max(float(xy[:, 1].max()) + pad, *p[:, 3].tolist())
    return x_lo, x_hi, y_lo, y_hi


def robot_of(sc: Scenario) -> MujocoRobot:
    """The robot of a scenario: its physics, its sample time and its plant's wheel base error."""
    extent = floor_extent(sc) if len(sc.physics.terrain.patches) else None
    return build_robot(
        sc.physics, sc.sample_time, extent=extent, wheel_base_error=sc.plant.wheel_base_error
    )


def check_scenario(sc: Scenario) -> None:
    """Everything :func:`closed_loop` would refuse, before any run (builds the robot once)."""
    robot_of(sc)


def _quat_axes(q: NDArray) -> tuple[NDArray, NDArray]:
    """The body's x and y axes in the world frame of unit quaternions ``q`` (..., 4) (w x y z);
    each (..., 3)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    ax = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=-1)
    ay = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], axis=-1)
    return ax, ay


def _hub_paths(robot: MujocoRobot, qpos: NDArray) -> tuple[NDArray, NDArray]:
    """The hubs' world positions (..., 2, 3) and the chassis heading (...,) [rad, wrapped]."""
    c = robot.chassis_qpos
    p, q = qpos[..., c : c + 3], qpos[..., c + 3 : c + 7]
    ax, ay = _quat_axes(q)
    az = np.cross(ax, ay)
    o = robot.hubs
    hubs = p[..., None, :] + (
        o[:, 0, None] * ax[..., None, :]
        + o[:, 1, None] * ay[..., None, :]
        + o[:, 2, None] * az[..., None, :]
    )
    return hubs, np.arctan2(ax[..., 1], ax[..., 0])


class SampleMotion(NamedTuple):
    """What a sample's physics steps did (:func:`sample_motion`), m runs.

    Attributes
    ----------
    slip, skid, xy, turn
        As :func:`measure_sample` returns them.
    encoder_distance : (m, 2) array
        ``r`` times each wheel joint's angle change over the sample [m]: what the wheel's
        encoder counts (the joint's angle, relative to the chassis).
    ground_distance : (m, 2) array
        Each hub's ground distance along the heading over the sample [m].
    """

    slip: NDArray
    skid: NDArray
    xy: NDArray
    turn: NDArray
    encoder_distance: NDArray
    ground_distance: NDArray


def measure_sample(
    robot: MujocoRobot, states: NDArray, sample_time: float
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """What a sample's physics steps did: the measured slip, the lateral skid, and the pose
    (the first four of :func:`sample_motion`).

    Parameters
    ----------
    robot : MujocoRobot
    states : (m, S + 1, nstate) arrays
        MuJoCo's FULLPHYSICS states at the sample's start and after each of its S physics
        steps.
    sample_time : float
        T_m [s].

    Returns
    -------
    slip : (m, 2) array
        ``1 - g / (r dphi)`` per wheel (right, left) [-]: ``g`` the hub's ground distance along
        the heading, ``dphi`` the wheel's rotation about its axle relative to the ground (the
        joint angle's change plus the chassis' rotation about the axle, so that the chassis
        rocking on its casters is no slip); 0 where ``|r dphi| <`` :data:`MIN_RIM_DISTANCE`.
    skid : (m,) array
        ``sum_j |dp_j . y_j| / T_m`` [m/s], ``p`` the axle centre, ``y_j`` the chassis' y axis
        in the ground plane at the step's mean heading.
    xy : (m, 2) array
        The axle centre at the sample's end [m].
    dtheta : (m,) array
        The heading's change over the sample [rad] (the sum of the steps' wrapped changes).
    """
    return tuple(sample_motion(robot, states, sample_time)[:4])


def sample_motion(robot: MujocoRobot, states: NDArray, sample_time: float) -> SampleMotion:
    """:func:`measure_sample`'s slip, skid, axle centre and heading change, and what the
    robot's own sensors see of the sample: the wheels' encoder distances and the hubs'
    ground distances (:class:`SampleMotion`)."""
    nq = robot.model.nq
    qpos, qvel = states[..., 1 : 1 + nq], states[..., 1 + nq : 1 + nq + robot.model.nv]
    hubs, heading = _hub_paths(robot, qpos)  # (m, S+1, 2, 3), (m, S+1)
    turn = np.diff(heading, axis=1)
    turn = turn - 2 * np.pi * np.round(turn / (2 * np.pi))
    mid = heading[:, :-1] + turn / 2
    c, s = np.cos(mid), np.sin(mid)
    move = np.diff(hubs[..., :2], axis=1)  # (m, S, 2, 2)
    ground = (move[..., 0] * c[..., None] + move[..., 1] * s[..., None]).sum(axis=1)  # (m, 2)
    w, d = robot.wheel_qpos, robot.chassis_dof
    # MuJoCo integrates positions with the step's new velocity: the chassis turned by h omega_j
    # (body frame) over step j, of which omega_j . axle about each axle
    spin = qvel[:, 1:, d + 3 : d + 6] @ robot.axles.T  # (m, S, 2)
    turned = qpos[:, -1, w] - qpos[:, 0, w]
    rotation = turned + robot.timestep * spin.sum(axis=1)
    rim = robot.wheel_radius * rotation
    defined = np.abs(rim) >= MIN_RIM_DISTANCE
    slip = np.where(defined, 1.0 - ground / np.where(defined, rim, 1.0), 0.0)
    axle = move.mean(axis=2)  # (m, S, 2): the axle centre's steps
    skid = np.abs(-axle[..., 0] * s + axle[..., 1] * c).sum(axis=1) / sample_time
    xy = hubs[:, -1, :, :2].mean(axis=1)
    encoder = robot.wheel_radius * turned
    return SampleMotion(slip, skid, xy, turn.sum(axis=1), encoder, ground)


#: Rim speed [m/s] below which the rolling resistance torque falls linearly to 0 (a dry
#: resistance has no defined direction at rest).
ROLLING_SPEED = 0.01


def rolling_torque(robot: MujocoRobot, physics: Physics, states: NDArray) -> NDArray:
    """Each wheel's rolling resistance over the next sample, a joint torque [N m], (m, 2).

    ``-c_rr N r clip(r dphi/dt / ROLLING_SPEED, -1, 1)``: ``c_rr`` under the wheel's hub
    (:meth:`Terrain.at <slipbench.closedloop.plants.body.Terrain.at>`), ``N = m g / 2``
    (:attr:`Body.weight_per_wheel <slipbench.closedloop.plants.body.Body.weight_per_wheel>`),
    against the joint's speed at the sample's start ``states`` (m, nstate); held over the
    sample.  The force ``c_rr N`` at the contact, as a torque between wheel and chassis.
    """
    nq = robot.model.nq
    qpos, qvel = states[:, 1 : 1 + nq], states[:, 1 + nq :]
    hubs, _ = _hub_paths(robot, qpos)  # (m, 2, 3)
    crr = physics.terrain.at(hubs[..., 0], hubs[..., 1])[1]
    r = robot.wheel_radius
    rim = r * qvel[:, robot.wheel_dof]
    load = physics.body.weight_per_wheel
    return -crr * load * r * np.clip(rim / ROLLING_SPEED, -1.0, 1.0)


def initial_state(robot: MujocoRobot, pose0: NDArray, rims0: NDArray) -> NDArray:
    """The MuJoCo state (FULLPHYSICS) of the robot settled with its axle centre at ``pose0``
    ``(x, y, theta)`` and moving with the rim speeds ``rims0`` (right, left) [m/s] without slip
    (chassis speed their mean, yaw rate their difference over the hubs' distance)."""
    mujoco = load_mujoco()
    m = robot.model
    data = mujoco.MjData(m)
    qpos = robot.rest_qpos.copy()
    c = robot.chassis_qpos
    hubs, heading = _hub_paths(robot, qpos)
    axle = hubs.mean(axis=0)
    turn = float(pose0[2]) - float(heading)
    ct, st = math.cos(turn), math.sin(turn)
    Rz = np.array([[ct, -st, 0.0], [st, ct, 0.0], [0.0, 0.0, 1.0]])
    p = qpos[c : c + 3] - axle
    qpos[c : c + 3] = Rz @ p + np.array([pose0[0], pose0[1], axle[2]])
    q = np.empty(4)
    yaw = np.array([math.cos(turn / 2), 0.0, 0.0, math.sin(turn / 2)])
    mujoco.mju_mulQuat(q, yaw, qpos[c + 3 : c + 7].copy())
    qpos[c + 3 : c + 7] = q
    data.qpos[:] = qpos
    vr, vl = (float(v) for v in rims0)
    v, omega = (vr + vl) / 2.0, (vr - vl) / robot.wheel_base
    th = float(pose0[2])
    # the free joint's linear velocity is its origin's: the axle's plus omega x (origin - axle)
    arm = qpos[c : c + 3] - np.array([pose0[0], pose0[1], axle[2]])
    lin = np.array([v * math.cos(th), v * math.sin(th), 0.0]) + np.cross([0.0, 0.0, omega], arm)
    d = robot.chassis_dof
    data.qvel[:] = 0.0
    data.qvel[d : d + 3] = lin
    mujoco.mj_kinematics(m, data)
    R = data.xmat[robot.chassis_body].reshape(3, 3)
    data.qvel[d + 3 : d + 6] = R.T @ np.array([0.0, 0.0, omega])
    data.qvel[robot.wheel_dof] = np.array([vr, vl]) / robot.wheel_radius
    state = np.empty(robot.state_size)
    mujoco.mj_getState(m, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return state


def _threads(runs: int) -> int:
    """Rollout threads: one per core for more than one run, none (the calling thread) else."""
    return min(os.cpu_count() or 1, runs) if runs > 1 else 0


def closed_loop(
    sc: Scenario,
    controller,
    noise: NDArray,
    pose0: NDArray,
    seed: int,
    *,
    on_step=None,
    keep: int | None = None,
    metric_spec: MetricSpec | None = None,
    first: int = 0,
) -> Traces:
    """The closed loops of ``controller`` on the MuJoCo plant of ``sc``, one per run of
    ``noise``.

    Parameters
    ----------
    sc : Scenario
        ``sc.physics.kind == "mujoco"``.
    controller : Controller
        A batched law.
    noise : (N, n, 7) array
        The runs' standard normals (:func:`~slipbench.closedloop.simulate.run_noise`; the
        slip-walk columns are not used).
    pose0 : (3,) array
        The initial pose [m, m, rad] (:func:`~slipbench.closedloop.simulate.initial_pose`).
    seed : int
        Recorded in the traces, and the root of the sensors' noise with a slip estimator
        (``sc.estimator``).
    on_step, keep, metric_spec, first
        As :func:`~slipbench.closedloop.simulate.simulate`'s (checked there); ``first`` is the
        index of the first run (the sensors' noise is that of runs ``first ..``).

    Returns
    -------
    Traces
        ``engine`` "mujoco", ``slip`` the measured slip, ``lateral_skid`` and ``slip_outside``
        set.
    """
    mujoco = load_mujoco()
    from mujoco import rollout

    N, n = sc.steps, noise.shape[1]
    T, vmax = sc.sample_time, sc.max_wheel_speed
    robot = robot_of(sc)
    S, r, model = robot.substeps, robot.wheel_radius, robot.model
    lo, hi = sc.slip_bounds
    bound = float(sc.slip_error_bound)
    pos_std = np.array([sc.position_std, sc.position_std, sc.heading_std])
    limit = float(sc.divergence_limit)
    pl = sc.plant
    delay, ramp, scale = pl.input_delay, pl.ramp(T), pl.wheel_scale()
    h = robot.timestep
    if pl.lags:  # the lag's decay over one physics step, its mean's weight, and q^j
        x = h / pl.motor_time_constant
        q, g = math.exp(-x), -math.expm1(-x) / x
        decay = q ** np.arange(S)
    nan = np.nan
    pose = np.full((N + 1, n, 3), nan)
    e_true = np.full((N + 1, n, 3), nan)
    e_meas = np.full((N, n, 3), nan)
    est_all = np.full((N, n, 2), nan)
    u_all = np.full((N, n, 2), nan)
    cmd_all = np.full((N, n, 2), nan)
    wheels_all = np.full((N, n, 2), nan)
    motor_all = np.full((N, n, 2), nan)
    slip_all = np.full((N, n, 2), nan)
    skid_all = np.full((N, n), nan)
    clipped = np.zeros(n, dtype=np.int64)
    outside = np.zeros(n, dtype=np.int64)
    diverged_at = np.full(n, N + 1, dtype=np.int64)
    ctrl_s = 0.0

    rims0 = pl.initial_motor(sc.ref_wheels[0], vmax)
    state = np.tile(initial_state(robot, pose0, rims0), (n, 1))
    prev = np.broadcast_to(np.clip(sc.ref_wheels[0], 0.0, vmax), (n, 2)).copy()
    lag = np.broadcast_to(rims0, (n, 2)).copy()  # the servo target's lag state [m/s]
    measured = np.zeros((n, 2))  # the slip measured over the previous sample
    estimating = sc.estimator is not None
    if estimating:  # the robot's sensors and slip estimator, every run (a stopped one at rest)
        sensed = sensing.start(sc.estimator, sc.sensors, n)
        bound_all = np.full((N, n, 2), nan)
        encoder_d, ground_d, turned = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n)
    pose[0] = pose0
    e_true[0] = kinematics.tracking_error(sc.ref_poses[0], pose[0])
    alive = within_limit(e_true[0, :, 0], e_true[0, :, 1], e_true[0, :, 2], limit)
    diverged_at[~alive] = 0
    terrain = sc.physics.terrain
    rolling = sc.physics.options.get("model") is None and (
        terrain.rolling_resistance > 0 or bool(np.any(terrain.patch_rolling_resistance > 0))
    )
    spec = mujoco.mjtState.mjSTATE_CTRL | (mujoco.mjtState.mjSTATE_QFRC_APPLIED if rolling else 0)
    nu = model.nu
    ctrl = np.zeros((n, S, nu + (model.nv if rolling else 0)))
    nq = model.nq
    datas = [mujoco.MjData(model) for _ in range(max(1, _threads(n)))]
    with rollout.Rollout(nthread=_threads(n)) as pool:
        for k in range(N):
            live = np.flatnonzero(alive)
            if live.size == 0:
                if on_step is not None:
                    on_step(k)
                continue
            zk = noise[k, live]
            p = pose[k, live]
            e = kinematics.tracking_error(sc.ref_poses[k], p + pos_std * zk[:, 0:3])
            if estimating:  # the estimate of sample k - 1's slip, its bound on sample k's
                raw = sensed.estimate[live]
                bound_all[k, live] = sensed.bound[live]
            else:
                raw = measured[live] + np.clip(sc.slip_std * zk[:, 3:5], -bound, bound)
            est = np.clip(raw, lo, hi)
            clipped[live] += (est != raw).sum(axis=1)
            t0 = time.perf_counter()
            cmd = controller(e, sc.ref_wheels[k], est)
            ctrl_s += time.perf_counter() - t0
            cmd_all[k, live] = cmd.wheels
            if delay == 0:
                wanted = cmd.wheels
            elif k >= delay:
                wanted = cmd_all[k - delay, live]
            else:
                wanted = np.broadcast_to(sc.ref_wheels[k], (live.size, 2))
            if ramp < math.inf:
                wanted = np.clip(wanted, prev[live] - ramp, prev[live] + ramp)
            applied = np.clip(wanted, 0.0, vmax)
            prev[live] = applied
            target = applied * scale  # rim speeds [m/s]
            if pl.lags:
                gap = lag[live] - target
                rims = target[:, None, :] + gap[:, None, :] * (g * decay)[None, :, None]
                lag[live] = target + gap * q**S
            else:
                rims = np.broadcast_to(target[:, None, :], (live.size, S, 2))
            run_ctrl = ctrl[: live.size]
            run_ctrl[:, :, robot.actuators] = rims / r
            if rolling:  # held over the sample: -c_rr N r against each wheel's rolling
                torque = rolling_torque(robot, sc.physics, state[live])
                run_ctrl[:, :, nu + robot.wheel_dof] = torque[:, None, :]
            states, _ = pool.rollout(
                model, datas, state[live], run_ctrl, nstep=S, control_spec=int(spec)
            )
            path = np.concatenate([state[live, None], states], axis=1)
            moved = sample_motion(robot, path, T)
            slip, skid, xy, turn = moved.slip, moved.skid, moved.xy, moved.turn
            if estimating:  # the sensors measure sample k; the estimate serves sample k + 1
                encoder_d[:], ground_d[:], turned[:] = 0.0, 0.0, 0.0
                encoder_d[live], ground_d[live] = moved.encoder_distance, moved.ground_distance
                turned[live] = turn
                truth = sensing.wheel_motion(encoder_d, ground_d, turned, T, scale)
                noise_k = sensor_noise(seed, k, n, first)
                sensed = sensing.advance(sc.estimator, sc.sensors, sensed, k, *truth, noise_k)
            state[live] = states[:, -1]
            nxt = np.column_stack([xy, p[:, 2] + turn])
            e_next = kinematics.tracking_error(sc.ref_poses[k + 1], nxt)
            e_meas[k, live], est_all[k, live], u_all[k, live] = e, est, cmd.u
            wheels_all[k, live] = applied
            motor_all[k, live] = r * states[:, -1, 1 + nq + robot.wheel_dof]
            slip_all[k, live], skid_all[k, live] = slip, skid
            outside[live] += ((slip < lo) | (slip > hi)).sum(axis=1)
            measured[live] = slip
            pose[k + 1, live], e_true[k + 1, live] = nxt, e_next
            ok = within_limit(e_next[:, 0], e_next[:, 1], e_next[:, 2], limit)
            diverged_at[live[~ok]] = k + 1
            alive[live[~ok]] = False
            if on_step is not None:
                on_step(k)
    traces = Traces(
        t=np.arange(N + 1) * T,
        pose=pose,
        ref_pose=sc.ref_poses,
        e_true=e_true,
        e_meas=e_meas,
        ref_wheels=sc.ref_wheels,
        slip=slip_all,
        slip_est=est_all,
        u=u_all,
        cmd=cmd_all,
        wheels=wheels_all,
        motor=motor_all,
        slip_clipped=clipped,
        diverged_at=diverged_at,
        controller_s=ctrl_s,
        controller=getattr(controller, "name", type(controller).__name__),
        seed=int(seed),
        engine=ENGINE,
        lateral_skid=skid_all,
        slip_outside=outside,
        slip_bound=bound_all if estimating else None,
    )
    if metric_spec is not None:
        from slipbench.closedloop.metrics import trace_sums

        traces = replace(traces, sums=trace_sums(traces, metric_spec))
    keep = n if keep is None else max(0, min(int(keep), n))
    return traces if keep == n else first_runs(traces, keep)
