"""The MJCF of the MuJoCo plant, generated from a :class:`~slipbench.closedloop.plants.body.Body`
and a :class:`~slipbench.closedloop.plants.body.Terrain` (string building only: no mujoco here).

The robot
---------
- ``chassis``: a free body whose frame is the axle's centre (x forward, y to the left, z up) at
  the wheels' height; its centre of mass is that point (:attr:`Body.weight_per_wheel
  <slipbench.closedloop.plants.body.Body.weight_per_wheel>`: the wheels carry the whole weight),
  its mass the robot's less the wheels'.  Its box is drawn, it touches nothing.  The robot's
  geoms touch the floor only (``contype`` 0), never each other.
- ``wheel_right`` / ``wheel_left``: hinges about the chassis' y axis at ``y = -b/2`` and
  ``+b/2``, positive angle forward, each of mass :data:`WHEEL_MASS_SHARE` m.  The tyre is an
  **ellipsoid** of semi-axes ``(r, w, r)`` with ``w =`` :data:`TYRE_HALF_WIDTH_PER_RADIUS` r: one
  contact point under the hub (a flat cylinder touches with its two rims and scrubs in every
  turn: measured |slip| p99 0.14 on a floor of mu 1).
- ``motor_right`` / ``motor_left``: velocity servos on the wheel joints, ``ctrl`` the wheel's
  target speed [rad/s] (unlimited: the closed loop saturates the command before), torque
  bounded by ``robot.wheel_torque`` (``forcerange``), gain ``kv`` (:func:`servo_gain`) that
  reaches that torque at a rim speed error of :data:`SERVO_SATURATION_SPEED`.
- two frictionless casters (spheres of the chassis, ``caster_offset`` behind and ahead of the
  axle, touching the floor at rest: :data:`CASTER_GAP` 0) with a soft, damped contact
  (:data:`CASTER_SOLREF`): the body's centre of mass sits on the axle, so at rest they carry
  0.3 % of the weight (measured), and they hold the chassis level against the wheels' reaction
  torques.  With a gap, the chassis rocked between them at every change of the wheel torque,
  and landing on a caster lifted the wheels off the floor (measured |slip| p99 0.047 of
  ltv_unicycle on mu = 1, against 0.0034 without the gap).

The floor
---------
Tyre-floor friction is the floor's: every floor geom has ``priority`` 1 (MuJoCo otherwise takes
the larger of the two geoms' frictions), so its ``friction``, ``condim``, ``solref`` and
``solimp`` hold for the contact.  Without patches of another friction the floor is one plane;
with them it is tiled by boxes whose top face is the plane ``z = 0`` (a plane has no region),
each with the mu :meth:`Terrain.at <slipbench.closedloop.plants.body.Terrain.at>` gives at its
centre, over ``extent`` (the region the caller's robot may reach; nothing holds it beyond).

Rolling resistance ``c_rr`` is not in the MJCF: the closed loop applies it
(:mod:`slipbench.closedloop.plants.mujoco`) as a torque on each wheel joint against its
rolling, ``c_rr N r`` with ``N = m g / 2``, from the ``c_rr`` under the wheel's hub, i.e. the
force ``c_rr N`` at the contact that :class:`~slipbench.closedloop.plants.body.Terrain`
describes.  MuJoCo's own rolling friction (``condim`` 6) cannot stand in for it: it is a dry
friction on the rolling itself, always sliding on a rolling wheel, and a sliding soft contact
pushes its normal force up (measured: 1976 N on a tyre that carries 99 N, and the robot
bouncing off the floor at c_rr 0.2).  The floor's contacts have ``condim`` 3.

Contact softness
----------------
MuJoCo's contacts are soft; their friction creeps under a tangential force.  With the default
``solref`` (0.02 s, 1) a 2 ms step gives 2-9 % spurious slip on a dry floor.  The floor here
has ``solref = (`` :data:`SOLREF_STEPS` ``h, 1)`` (the stiffest time constant MuJoCo accepts is
2 h), ``solimp`` :data:`SOLIMP`, an elliptic friction cone and ``impratio``
:data:`IMPRATIO` (stiffer friction than normal force): the measured |slip| p99 on mu = 1 is
below 1e-2 (tests/closedloop/plants/test_mujoco.py).
"""

from __future__ import annotations

import numpy as np

from slipbench.closedloop.plants.body import Body, Terrain

__all__ = [
    "ACTUATORS",
    "CASTER_GAP",
    "CHASSIS",
    "DEFAULT_TIMESTEP",
    "IMPRATIO",
    "SERVO_SATURATION_SPEED",
    "SOLIMP",
    "SOLREF_STEPS",
    "TYRE_HALF_WIDTH_PER_RADIUS",
    "WHEEL_JOINTS",
    "WHEEL_MASS_SHARE",
    "floor_cells",
    "robot_mjcf",
    "servo_gain",
    "solref",
]

#: Name of the generated chassis body (a free joint; its frame is the axle's centre).
CHASSIS = "chassis"
#: Names of the generated wheel joints, right then left (the order of the wheel commands).
WHEEL_JOINTS = ("wheel_right", "wheel_left")
#: Names of the generated velocity servos, right then left.
ACTUATORS = ("motor_right", "motor_left")
#: The physics step h [s] when ``simulation.mujoco.timestep`` is absent.
DEFAULT_TIMESTEP = 0.001
#: Rim speed error [m/s] at which a servo's torque reaches ``wheel_torque``: ``kv = torque r /
#: 0.02 m/s`` (30 N m s/rad for the derived robot of b = 0.5 m).
SERVO_SATURATION_SPEED = 0.02
#: Each wheel's mass as a share of the robot's.
WHEEL_MASS_SHARE = 0.05
#: The tyre ellipsoid's half width over the wheel radius.
TYRE_HALF_WIDTH_PER_RADIUS = 0.25
#: The casters' radius over the wheel radius.
CASTER_RADIUS_PER_RADIUS = 0.3
#: The casters' clearance over the floor at rest, per wheel radius: 0, they touch it.
CASTER_GAP = 0.0
#: The casters' contact (time constant [s], damping ratio): ten times softer than the tyres',
#: so that they carry almost no weight at rest and take the wheels' reaction torques smoothly.
CASTER_SOLREF = (0.02, 1.0)
#: The contact's time constant in physics steps (``solref[0] = 2 h``, MuJoCo's smallest).
SOLREF_STEPS = 2.0
#: The contact's impedance (dmin, dmax, width [m]).
SOLIMP = (0.99, 0.999, 0.001)
#: The friction cone.
CONE = "elliptic"
#: Friction over normal impedance (elliptic cones).
IMPRATIO = 10.0
#: Half thickness of a floor tile [m].
TILE_HALF_THICKNESS = 0.05


def solref(timestep: float) -> tuple[float, float]:
    """``(time constant [s], damping ratio)`` of the floor's contacts at step ``timestep``."""
    return SOLREF_STEPS * float(timestep), 1.0


def servo_gain(body: Body) -> float:
    """The velocity servo's ``kv`` [N m s/rad]: ``wheel_torque`` at a rim speed error of
    :data:`SERVO_SATURATION_SPEED`, i.e. ``torque r / 0.02 m/s``."""
    return body.wheel_torque * body.wheel_radius / SERVO_SATURATION_SPEED


def floor_cells(terrain: Terrain, extent) -> list[tuple[float, float, float, float, float]]:
    """The floor's tiles ``(x_lo, x_hi, y_lo, y_hi, mu)`` over ``extent``.

    The patch edges inside ``extent = (x_lo, x_hi, y_lo, y_hi)`` [m] cut it into a grid; each
    cell gets the friction :meth:`Terrain.at` gives at its centre (the last listed patch
    wins), and neighbouring cells of one row with equal friction are merged.
    """
    x_lo, x_hi, y_lo, y_hi = (float(v) for v in extent)
    p = np.asarray(terrain.patches, dtype=float).reshape(-1, 4)
    xs = np.unique(np.clip(np.concatenate([[x_lo, x_hi], p[:, 0], p[:, 1]]), x_lo, x_hi))
    ys = np.unique(np.clip(np.concatenate([[y_lo, y_hi], p[:, 2], p[:, 3]]), y_lo, y_hi))
    cx, cy = (xs[:-1] + xs[1:]) / 2, (ys[:-1] + ys[1:]) / 2
    mu = terrain.at(cx[None, :], cy[:, None])[0]  # (rows y, columns x)
    out = []
    for j in range(cy.size):
        start = 0
        for i in range(1, cx.size + 1):
            if i == cx.size or mu[j, i] != mu[j, start]:
                out.append((xs[start], xs[i], ys[j], ys[j + 1], mu[j, start]))
                start = i
    return [tuple(float(v) for v in c) for c in out]


def _num(x: float) -> str:
    return f"{float(x):.12g}"


def _vec(*xs: float) -> str:
    return " ".join(_num(x) for x in xs)


def _floor_contact(mu: float) -> str:
    """The contact attributes of a floor geom of friction mu."""
    return f'condim="3" friction="{_vec(mu, 0.005, 0.0001)}"'


def robot_mjcf(
    body: Body,
    terrain: Terrain,
    *,
    timestep: float = DEFAULT_TIMESTEP,
    extent=None,
) -> str:
    """The MJCF text of the robot on the terrain (module docstring).

    Parameters
    ----------
    body : Body
        The robot.
    terrain : Terrain
        The floor.
    timestep : float
        The physics step h [s].
    extent : (x_lo, x_hi, y_lo, y_hi), optional
        The region [m] the floor covers when the terrain has patches of another friction
        (required then); ignored without them (the floor is an infinite plane).

    Returns
    -------
    str
        An MJCF document (``mujoco.MjModel.from_xml_string`` compiles it).
    """
    b, r, m = body.wheel_base, body.wheel_radius, body.mass
    m_wheel = WHEEL_MASS_SHARE * m
    m_chassis = m - 2.0 * m_wheel
    w = TYRE_HALF_WIDTH_PER_RADIUS * r
    # the chassis as a box of b x b/2 x r/2 for its inertia (drawn smaller than the track)
    lx, ly, lz = b, b / 2.0, r / 2.0
    chassis_inertia = (
        m_chassis * (ly**2 + lz**2) / 12.0,
        m_chassis * (lx**2 + lz**2) / 12.0,
        m_chassis * (lx**2 + ly**2) / 12.0,
    )
    wheel_inertia = (m_wheel * r**2 / 4.0, m_wheel * r**2 / 2.0, m_wheel * r**2 / 4.0)
    rc = CASTER_RADIUS_PER_RADIUS * r
    caster_z = -r + rc + CASTER_GAP * r  # in the chassis frame, whose origin is at height r
    kv, torque = servo_gain(body), body.wheel_torque
    box_y = max(b / 2 - 2 * w, b / 4)  # the drawn box's half width, between the tyres
    ref = solref(timestep)
    floor = (
        f'priority="1" solref="{_vec(*ref)}" solimp="{_vec(*SOLIMP)}" '
        'contype="1" conaffinity="1" rgba="0.55 0.6 0.55 1"'
    )
    if not np.any(np.asarray(terrain.patch_friction) != terrain.friction):  # one friction
        floors = [
            f'    <geom name="floor" type="plane" size="0 0 1" {floor} '
            f"{_floor_contact(terrain.friction)}/>"
        ]
    else:
        if extent is None:
            msg = "robot_mjcf: a terrain with patches needs the floor's extent"
            raise ValueError(msg)
        floors = []
        h = TILE_HALF_THICKNESS
        for k, (x0, x1, y0, y1, mu) in enumerate(floor_cells(terrain, extent)):
            floors.append(
                f'    <geom name="floor_{k}" type="box" '
                f'pos="{_vec((x0 + x1) / 2, (y0 + y1) / 2, -h)}" '
                f'size="{_vec((x1 - x0) / 2, (y1 - y0) / 2, h)}" {floor} '
                f"{_floor_contact(mu)}/>"
            )
    wheels = []
    for joint, side in zip(WHEEL_JOINTS, (-1.0, 1.0), strict=True):
        wheels.append(
            f"""      <body name="{joint}" pos="{_vec(0, side * b / 2, 0)}">
        <joint name="{joint}" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="{_num(m_wheel)}" diaginertia="{_vec(*wheel_inertia)}"/>
        <geom name="{joint}_tyre" type="ellipsoid" size="{_vec(r, w, r)}" mass="0"
              contype="0" conaffinity="1" rgba="0.15 0.15 0.15 1"/>
      </body>"""
        )
    casters = [
        f'      <geom name="caster_{name}" type="sphere" size="{_num(rc)}" '
        f'pos="{_vec(x, 0, caster_z)}" mass="0" priority="2" condim="1" '
        f'solref="{_vec(*CASTER_SOLREF)}" '
        'contype="0" conaffinity="1" rgba="0.4 0.4 0.4 1"/>'
        for name, x in (("rear", -body.caster_offset), ("front", body.caster_offset))
    ]
    actuators = [
        f'    <velocity name="{act}" joint="{joint}" kv="{_num(kv)}" ctrllimited="false" '
        f'forcelimited="true" forcerange="{_vec(-torque, torque)}"/>'
        for act, joint in zip(ACTUATORS, WHEEL_JOINTS, strict=True)
    ]
    nl = "\n"
    return f"""<mujoco model="slipbench_robot">
  <!-- generated by slipbench.closedloop.plants.mjcf: b {_num(b)} m, r {_num(r)} m, \
m {_num(m)} kg, wheel torque {_num(torque)} N m -->
  <option timestep="{_num(timestep)}" integrator="implicitfast" cone="{CONE}" \
impratio="{_num(IMPRATIO)}"/>
  <worldbody>
{nl.join(floors)}
    <body name="{CHASSIS}" pos="{_vec(0, 0, r)}">
      <freejoint name="{CHASSIS}"/>
      <inertial pos="0 0 0" mass="{_num(m_chassis)}" diaginertia="{_vec(*chassis_inertia)}"/>
      <geom name="{CHASSIS}_box" type="box" size="{_vec(lx / 2, box_y, lz / 2)}" \
mass="0" contype="0" conaffinity="0" rgba="0.2 0.35 0.7 1"/>
{nl.join(casters)}
{nl.join(wheels)}
    </body>
  </worldbody>
  <actuator>
{nl.join(actuators)}
  </actuator>
</mujoco>
"""
