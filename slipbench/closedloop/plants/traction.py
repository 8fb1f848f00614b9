"""The traction-limited kinematic plant (``simulation.plant: traction``): the kinematic plant
(3) whose wheels transmit a bounded ground force, so the slip and the sideways skid are made
by the floor instead of prescribed.

The model, from first principles (SI units throughout)
-------------------------------------------------------
**Body.**  A rigid body of mass ``m`` [kg] whose centre of mass is the axle's midpoint
(:attr:`~slipbench.closedloop.plants.body.Body.weight_per_wheel`: the caster carries no
weight, so it has no friction and is left out), with yaw inertia ``I = m (b/2)^2`` [kg m^2]
(the mass on the wheels' track, ``b`` the plant's wheel base).  Its state over the floor is
the pose ``(x, y, theta)`` and its velocity in the body frame: forward speed ``u`` [m/s],
lateral speed ``w`` [m/s] (along the body's y axis, to the left) and yaw rate ``r`` [rad/s].
The forward speed and the yaw rate are kept as the *ground speeds of the two contact points
along the wheels' heading*, ``g_R = u + r b/2`` and ``g_L = u - r b/2`` [m/s] (the same
two numbers: ``u = (g_R + g_L)/2``, ``r = (g_R - g_L)/b``), so that a wheel that grips gives
its ground speed exactly the rim speed.  The body-frame equations (a rotating frame) are

    m (du/dt - r w) = H_R + H_L - R_R - R_L,      m (dw/dt + r u) = F_y,
    I dr/dt = (b/2) (H_R - R_R - H_L + R_L),

and with ``I = m (b/2)^2`` each wheel's contact point moves as a point of mass ``M = m/2``
of its own: ``M dg_i/dt = H_i - R_i + M r w``.  (Another inertia couples the wheels: a force
on one moves the other's contact point.)  The lateral forces act on the axle, through the
centre of mass: no yaw moment.

**Wheels.**  Each wheel's rim speed ``c_i`` [m/s] is what the kinematic plant delivers
(:mod:`slipbench.closedloop.plant`: delay, ramp, saturation to ``[0, v^M]``, radius scale
``1 + eps_i``, motor lag, in that order, all before the physics); the wheel is massless, a
stiff velocity servo.  ``N = m g / 2`` [N] presses each wheel on the floor, whose
``mu_i`` and ``c_rr,i`` are those of :meth:`~slipbench.closedloop.plants.body.Terrain.at`
under the wheel's contact point.  The tyre's longitudinal ground force (its *thrust*) is
``|H_i| <= min(mu_i N, tau / r_i)`` [N] (``tau`` the motor's torque, ``r_i = (1 + eps_i) r``
the wheel's true radius; the friction's bound is shared with the lateral force, below).
Rolling resistance ``R_i = c_rr,i N`` opposes the contact point's motion over the ground
while the rim turns (a wheel whose rim is still does not roll and feels none); it can stop
that motion but never reverse it (it is static at rest), and it takes no friction: the net
longitudinal force is thrust minus resistance, as a drawbar pull.

**Friction: a circle per wheel, maximal dissipation.**  The floor's Coulomb friction is
isotropic (the same mu along and across the tyre, as MuJoCo's default contact), so each
wheel's ground force lies in its *friction circle* ``H_i^2 + F_i^2 <= (mu_i N)^2`` (``F_i``
its lateral force).  A contact that slides pushes against its slip velocity (Coulomb's
maximal dissipation): the force is the one that would make it grip, scaled radially onto the
circle, so a spinning wheel keeps the lateral grip in proportion to the lateral share of its
demand (not none, as a "longitudinal first" rule would give: that let each ZOH command step
take all lateral grip for a sub-step).  Both wheels' lateral forces act on the axle; the
robot's lateral demand is shared between them in proportion to their mu.

**Time-stepping.**  Each sample ``T_m`` is cut into ``S`` sub-steps of ``h = T_m / S``
(:data:`TRACTION_SUBSTEPS` unless ``simulation.substeps`` says otherwise).  Within a sub-step
the velocities are constant; the forces are those of an implicit (velocity-level) Coulomb
model, the standard time-stepping treatment of friction: each force is the one that would
make its contact's relative velocity zero at the end of the sub-step, projected on its
bound.  Per sub-step, with ``c_i`` the mean rim speed over the sub-step (the motor lag's
exact mean, as :func:`slipbench.closedloop.plant.advance`):

1. *demand*: the thrust that would bring ``g_i`` to ``c_i``, ``need_i = M ((c_i - g_i)/h -
   r w) + R_i``, and the lateral force that would hold the path the rim speeds drive,
   ``need_y = m (r_c u_c - w/h)`` (``u_c, r_c`` of the rim speeds: the centripetal demand,
   and what stops a skid), wheel ``i``'s share ``s_i = need_y mu_i / (mu_R + mu_L)``;
2. *projection*, per wheel:

   - where the motor binds first (``tau / r_i < mu_i N`` and ``|need_i| > tau / r_i``: a
     floor that grips better than the motor pushes) the motor *stalls*: thrust
     ``+-tau / r_i``, the tyre still grips, so the rim turns with the ground (``c_i = g_i``,
     and the motor's rim speed, the lag's state, is set to it: no slip), and the lateral
     force is ``s_i`` within the friction left, ``sqrt((mu_i N)^2 - H_i^2)``;
   - else, within the circle (``|(need_i, s_i)| <= mu_i N``) the wheel *grips*:
     ``g_i = c_i``; outside it ``(H_i, F_i) = (need_i, s_i) mu_i N / |(need_i, s_i)|``
     and the wheel *spins* (``c_i > g_i``, accelerating) or *skids* (``c_i < g_i``,
     braking): rim and ground part;

3. *velocities*: a wheel that does not grip moves by its force, ``g_i += h (H_i / M + r
   w)`` (then the rolling resistance), less than the gap; where both wheels' lateral forces
   are their shares the robot *holds its path*, ``w = 0``, else it *skids sideways*,
   ``w += h ((F_R + F_L)/m - r u)`` (``u, r`` of the new ground speeds);
4. *pose*: the exact motion of the constant body twist ``(u, w, r)`` over ``h``: the chord
   ``(u, w) h sinc(r h / 2)`` along the mean heading ``theta + r h / 2``
   (:func:`slipbench.design.model.zoh_step` when ``w = 0``).

Where a contact switches between grip and slip the forces and velocities are continuous (at
the circle, the projection is the grip force itself).

**What is measured** (the rule both physical plants follow), per wheel and sample: the slip
``i = 1 - (ground distance of the contact point along the wheel's heading) / (rim
distance)``, the distances ``sum_j g_i h`` and ``sum_j c_i h`` over the sample's
sub-steps; where the rim distance is below :data:`MIN_RIM_DISTANCE` (1e-9 m) the slip is
undefined and recorded as 0.  The lateral skid is ``mean_j |w|`` over the sample [m/s].
The slip estimate the controllers get at sample ``k`` is the slip measured over sample
``k - 1`` (0 at ``k = 0``) plus the config's noise, clipped as on the kinematic plant
(:mod:`slipbench.closedloop.simulate`); ``simulation.slip`` is not used.

**Reduction.**  Where every force stays within its bound (``mu`` and ``tau`` large, ``c_rr
= 0``) every wheel grips and ``w`` stays 0: each sub-step is then, operation for operation,
the kinematic plant's exact arc at zero slip, and the poses and rim speeds equal those of
:func:`slipbench.closedloop.plant.advance` with slip 0 and the same sub-steps bit for bit
(tests/closedloop/plants/test_traction.py).  The plant starts, at ``t_0``, moving with the
reference: ``g_i`` the rim speeds at ``t_0``, ``w = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.plant import lag_substep
from slipbench.closedloop.plants.body import Physics, Terrain

__all__ = [
    "MIN_RIM_DISTANCE",
    "TRACTION_SUBSTEPS",
    "Motion",
    "Sample",
    "Traction",
    "advance_sample",
    "measured_slip",
    "start",
]

#: Sub-steps per sample of the traction plant when ``simulation.substeps`` is absent: 20, a
#: sub-step of 5 ms at the paper's T_m = 0.1 s.  Measured (docs/guide/physics.md: the paper
#: config, 20 runs, every controller whose runs do not diverge): against 400 sub-steps the
#: mean rms e_y moves by at most 1.9 % on mu 1 and 2.2 % on mu 0.3 with 20 (3.3 % and 16 %
#: with 1); the friction decisions are first order in h, so the error falls as 1/S.
TRACTION_SUBSTEPS = 20

#: Rim distance over a sample [m] below which the measured slip is undefined (recorded as 0).
MIN_RIM_DISTANCE = 1e-9


@dataclass(frozen=True)
class Traction:
    """The constants of the traction plant, in the units of the module docstring.

    Attributes
    ----------
    wheel_base : float
        The plant's b [m] (``(1 + eps_b)`` times the design's).
    mass : float
        m [kg].
    load : float
        N = m g / 2 [N], on each wheel.
    motor_force : (2,) array
        ``tau / r_i`` [N], the thrust each wheel's motor can give (right, left), with the
        wheel's true radius ``r_i = (1 + eps_i) r``.
    terrain : Terrain
        The floor.
    """

    wheel_base: float
    mass: float
    load: float
    motor_force: NDArray
    terrain: Terrain

    @classmethod
    def of(cls, physics: Physics, wheel_base: float, wheel_scale: NDArray) -> Traction:
        """The plant of ``physics`` on a robot of the plant's wheel base [m] and radius
        scales ``(1 + eps_r, 1 + eps_l)``."""
        body = physics.body
        radius = body.wheel_radius * np.asarray(wheel_scale, dtype=float)
        return cls(
            wheel_base=float(wheel_base),
            mass=float(body.mass),
            load=float(body.weight_per_wheel),
            motor_force=body.wheel_torque / radius,
            terrain=physics.terrain,
        )

    @property
    def wheel_mass(self) -> float:
        """M = m / 2 [kg]: the mass each wheel's contact point carries."""
        return 0.5 * self.mass

    def floor(self, pose: NDArray) -> tuple[NDArray, NDArray]:
        """mu and c_rr under each wheel's contact point, (n, 2) each (right, left), for the
        poses (n, 3); the right wheel is at ``-b/2`` on the body's y axis."""
        t = self.terrain
        if t.patches.shape[0] == 0:
            n = pose.shape[0]
            return np.full((n, 2), t.friction), np.full((n, 2), t.rolling_resistance)
        half = 0.5 * self.wheel_base
        s, c = np.sin(pose[:, 2]), np.cos(pose[:, 2])
        x = np.stack([pose[:, 0] + half * s, pose[:, 0] - half * s], axis=-1)
        y = np.stack([pose[:, 1] - half * c, pose[:, 1] + half * c], axis=-1)
        return t.at(x, y)


class Motion(NamedTuple):
    """The traction plant's state of ``n`` runs at a sample boundary.

    Attributes
    ----------
    pose : (n, 3) array
        ``[x, y, theta]`` [m, m, rad].
    ground : (n, 2) array
        ``g_R, g_L``: ground speed of each wheel's contact point along the wheel's heading
        [m/s] (the forward speed and the yaw rate).
    lateral : (n,) array
        w: speed of the axle's centre along the body's y axis [m/s].
    motor : (n, 2) array
        Delivered rim speeds [m/s] (the motor lag's state, :mod:`slipbench.closedloop.plant`).
    """

    pose: NDArray
    ground: NDArray
    lateral: NDArray
    motor: NDArray


def start(pose0: NDArray, motor0: NDArray, runs: int) -> Motion:
    """The state at ``t_0`` of ``runs`` runs: the pose (3,), moving with the rim speeds
    ``motor0`` (2,) at ``t_0`` (each contact point's ground speed is its rim speed), no skid."""
    motor = np.broadcast_to(np.asarray(motor0, dtype=float), (runs, 2)).copy()
    return Motion(
        pose=np.broadcast_to(np.asarray(pose0, dtype=float), (runs, 3)).copy(),
        ground=motor.copy(),
        lateral=np.zeros(runs),
        motor=motor,
    )


def measured_slip(ground_distance: NDArray, rim_distance: NDArray) -> NDArray:
    """``1 - ground / rim`` distance over a sample (any equal shapes) [-], 0 where the rim
    distance is below :data:`MIN_RIM_DISTANCE` (slip undefined)."""
    defined = np.abs(rim_distance) >= MIN_RIM_DISTANCE
    return np.where(defined, 1.0 - ground_distance / np.where(defined, rim_distance, 1.0), 0.0)


class Sample(NamedTuple):
    """What one sample of the traction plant did (:func:`advance_sample`), n runs.

    Attributes
    ----------
    state : Motion
        The state at the end of the sample.
    slip : (n, 2) array
        The measured slip [-] (the module docstring's rule).
    skid : (n,) array
        The lateral skid over the sample [m/s].
    rim_distance, ground_distance : (n, 2) arrays
        Each wheel's rim distance and its contact point's ground distance along the wheel's
        heading over the sample [m] (what the slip is measured from; a robot's encoders and
        its gyro and speed source see them).
    """

    state: Motion
    slip: NDArray
    skid: NDArray
    rim_distance: NDArray
    ground_distance: NDArray


def advance_sample(
    plant: Traction,
    state: Motion,
    target: NDArray,
    sample_time: float,
    substeps: int,
    lag: tuple[float, float] | None,
) -> Sample:
    """One sample of the traction plant from the motor target on, for every run at once.

    Parameters
    ----------
    plant : Traction
    state : Motion
        The state at the start of the sample (n runs).
    target : (n, 2) array
        ``s w_k``: the applied wheel speeds times the radius scale [m/s], the motor's target.
    sample_time : float
        T_m [s].
    substeps : int
        S >= 1.
    lag : (q, g) or None
        :meth:`~slipbench.closedloop.plant.PlantModel.lag`; None: no lag.

    Returns
    -------
    Sample
        The state at the end of the sample, the measured slip (n, 2) [-], the lateral skid
        (n,) [m/s] and the rim and ground distances (n, 2) [m] over the sample (the module
        docstring's rules).
    """
    pose, ground, w, motor = state
    b, m, big_n = plant.wheel_base, plant.mass, plant.load
    wm = plant.wheel_mass
    h = sample_time / substeps
    # the sub-step's constants (the kernel computes the same ones: the same bits)
    wm_h, h_wm, m_h, h_m = wm / h, h / wm, m / h, h / m
    patches = plant.terrain.patches.shape[0] > 0
    if not patches:  # one floor: the lookup is a constant
        mu, crr = plant.floor(pose)
    rim_dist = np.zeros_like(target)
    ground_dist = np.zeros_like(target)
    skid = np.zeros_like(w)
    for _ in range(substeps):
        mean, end = lag_substep(target, motor, lag)  # the rim speeds the motor delivers
        if patches:
            mu, crr = plant.floor(pose)
        grip = mu * big_n
        force = plant.motor_force
        yaw = (ground[:, 0] - ground[:, 1]) / b
        turn = (yaw * w)[:, None]  # the rotating frame's r w, of the sub-step's start
        # 1. the forces that would make every contact grip: each wheel's thrust, and the
        # lateral force of the path the rim speeds drive, shared in proportion to mu
        resist = np.where(mean > 0.0, crr * big_n, 0.0)
        need = wm_h * (mean - ground) - wm * turn + resist
        u_rim = 0.5 * (mean[:, 0] + mean[:, 1])
        yaw_rim = (mean[:, 0] - mean[:, 1]) / b
        need_y = m * (yaw_rim * u_rim) - m_h * w
        share = need_y[:, None] * (mu / (mu[:, 0:1] + mu[:, 1:2]))
        # 2. projected on each wheel's friction circle (radially: a sliding contact pushes
        # against its slip velocity), or the motor's bound with the lateral force in the
        # friction left when the motor binds first (it stalls; the tyre grips)
        stalls = (np.abs(need) > force) & (force < grip)
        motor_thrust = np.clip(need, -force, force)
        left = np.sqrt(np.maximum(grip * grip - motor_thrust * motor_thrust, 0.0))
        norm = np.sqrt(need * need + share * share)
        scale = np.where(norm > grip, grip / np.where(norm > grip, norm, 1.0), 1.0)
        thrust = np.where(stalls, motor_thrust, need * scale)
        side = np.where(stalls, np.clip(share, -left, left), share * scale)
        holds = ~stalls & (norm <= grip)
        # 3. the new velocities: a gripping wheel's ground speed is its rim speed, the others
        # move by their force (then the rolling resistance, which never reverses them); the
        # robot holds its path where both wheels meet their lateral share, else it skids
        free = ground + h_wm * thrust + h * turn
        stop = h_wm * resist
        ground = np.where(holds, mean, free - np.clip(free, -stop, stop))
        rim = np.where(stalls, ground, mean)
        motor = np.where(stalls, ground, end)
        u = 0.5 * (ground[:, 0] + ground[:, 1])
        yaw = (ground[:, 0] - ground[:, 1]) / b
        central = yaw * u
        met = (side == share).all(axis=-1)
        w = np.where(met, 0.0, w + h_m * (side[:, 0] + side[:, 1]) - h * central)
        # 3. the exact motion of the body twist (u, w, yaw) over h
        pose = glide(pose, u, w, yaw, h)
        rim_dist = rim_dist + rim * h
        ground_dist = ground_dist + ground * h
        skid = skid + np.abs(w)
    slip = measured_slip(ground_dist, rim_dist)
    return Sample(Motion(pose, ground, w, motor), slip, skid / substeps, rim_dist, ground_dist)


def glide(pose: NDArray, u: NDArray, w: NDArray, yaw: NDArray, h: float) -> NDArray:
    """The pose (n, 3) after ``h`` [s] of the constant body twist: forward speed ``u``,
    lateral speed ``w`` [m/s] and yaw rate ``yaw`` [rad/s], each (n,); with ``w = 0`` the
    arithmetic of :func:`slipbench.design.model.zoh_step` (the same bits)."""
    half = 0.5 * yaw * h
    arc = np.sinc(half / math.pi)
    chord = u * h * arc
    drift = w * h * arc
    heading = pose[:, 2] + half
    c, s = np.cos(heading), np.sin(heading)
    return np.stack(
        [
            pose[:, 0] + chord * c - drift * s,
            pose[:, 1] + chord * s + drift * c,
            pose[:, 2] + 2.0 * half,
        ],
        axis=-1,
    )
