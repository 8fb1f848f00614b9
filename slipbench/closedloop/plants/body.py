"""The physical robot and its terrain: the plain data both physical plants read.

:class:`Body` is the robot as a rigid body (mass, wheel radius, wheel torque, caster), each
quantity given by the config or derived from the wheel base by a documented rule
(:meth:`Body.derive`); :class:`Terrain` the floor (Coulomb friction, rolling resistance, and
rectangular patches of other values).  No I/O, no config types: the edges build them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["GRAVITY", "Body", "Physics", "Terrain"]

#: g [m/s^2].
GRAVITY = 9.81

#: The derived defaults of :meth:`Body.derive`, relative to the wheel base b [m]: a robot of
#: b = 0.5 m gets r = 0.10 m, 20.2 kg, 5.9 N m per wheel and its caster 0.25 m behind the axle
#: (the MJCF differential drive first measured against MuJoCo, docs/guide/physics.md).
RADIUS_PER_BASE = 0.2
#: mass [kg] per b^2 [m^2]: 80.8 kg/m^2 (20.2 kg at b = 0.5 m).
MASS_PER_BASE2 = 80.8
#: Per-wheel torque as a share of ``m g r``: 0.3, enough for 0.6 g on two driven wheels on a
#: floor of mu = 1 (so the traction limit, not the motor, bounds the force on any floor).
TORQUE_PER_WEIGHT_RADIUS = 0.3
#: The caster's distance behind the axle, per b: 0.5.
CASTER_PER_BASE = 0.5


@dataclass(frozen=True)
class Body:
    """A differential-drive robot as a rigid body.

    Attributes
    ----------
    wheel_base : float
        b [m], distance between the wheel centres.
    wheel_radius : float
        r [m].
    mass : float
        m [kg], the whole robot.
    wheel_torque : float
        Largest torque of each wheel's motor [N m].
    caster_offset : float
        Distance of the passive caster behind the axle [m] (it steadies the robot, see
        :attr:`weight_per_wheel`).
    """

    wheel_base: float
    wheel_radius: float
    mass: float
    wheel_torque: float
    caster_offset: float

    @classmethod
    def derive(
        cls,
        wheel_base: float,
        *,
        wheel_radius: float | None = None,
        mass: float | None = None,
        wheel_torque: float | None = None,
        caster_offset: float | None = None,
    ) -> Body:
        """The body with the given numbers and the derived default for each one left None:
        ``r = 0.2 b``, ``m = 80.8 kg/m^2 b^2``, ``torque = 0.3 m g r`` per wheel,
        ``caster_offset = 0.5 b`` (that robot's numbers at b = 0.5 m)."""
        b = float(wheel_base)
        r = RADIUS_PER_BASE * b if wheel_radius is None else float(wheel_radius)
        m = MASS_PER_BASE2 * b * b if mass is None else float(mass)
        tau = TORQUE_PER_WEIGHT_RADIUS * m * GRAVITY * r if wheel_torque is None else wheel_torque
        caster = CASTER_PER_BASE * b if caster_offset is None else float(caster_offset)
        return cls(b, r, m, float(tau), caster)

    @property
    def weight_per_wheel(self) -> float:
        """N [N] on each driven wheel, ``m g / 2``: the centre of mass sits above the axle's
        midpoint, so the caster only steadies the robot and carries no weight."""
        return self.mass * GRAVITY / 2.0


@dataclass(frozen=True)
class Terrain:
    """The floor: friction and rolling resistance, with rectangular patches of their own.

    Attributes
    ----------
    friction : float
        mu [-], the Coulomb friction of tyre on floor outside every patch.
    rolling_resistance : float
        c_rr [-]: a rolling wheel feels a force ``c_rr N`` against its rolling (sand: 0.1-0.3).
    patches : (k, 4) array
        ``[x_lo, x_hi, y_lo, y_hi]`` [m] of each patch, in the config's order; where patches
        overlap the last one listed holds.
    patch_friction, patch_rolling_resistance : (k,) arrays
        mu and c_rr on each patch.
    """

    friction: float = 1.0
    rolling_resistance: float = 0.0
    patches: NDArray = field(default_factory=lambda: np.zeros((0, 4)))
    patch_friction: NDArray = field(default_factory=lambda: np.zeros(0))
    patch_rolling_resistance: NDArray = field(default_factory=lambda: np.zeros(0))

    def at(self, x: NDArray, y: NDArray) -> tuple[NDArray, NDArray]:
        """mu and c_rr under the points ``(x, y)`` [m] (any equal shapes); a patch holds on
        its closed rectangle."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        mu = np.full(np.broadcast(x, y).shape, self.friction)
        crr = np.full_like(mu, self.rolling_resistance)
        for (x_lo, x_hi, y_lo, y_hi), m, c in zip(
            self.patches, self.patch_friction, self.patch_rolling_resistance, strict=True
        ):
            inside = (x >= x_lo) & (x <= x_hi) & (y >= y_lo) & (y <= y_hi)
            mu = np.where(inside, m, mu)
            crr = np.where(inside, c, crr)
        return mu, crr

    @property
    def lowest_friction(self) -> float:
        """The smallest mu anywhere on the floor."""
        return float(min([self.friction, *self.patch_friction.tolist()]))


@dataclass(frozen=True)
class Physics:
    """A physical plant of a scenario: which one, the robot's body and its floor.

    Attributes
    ----------
    kind : {"traction", "mujoco"}
        The plant (:mod:`slipbench.closedloop.plants`).
    body : Body
    terrain : Terrain
    options : dict
        The plant's own settings (``simulation.mujoco`` for MuJoCo), JSON-ready; empty for
        the traction plant.
    """

    kind: str
    body: Body
    terrain: Terrain = field(default_factory=Terrain)
    options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in ("traction", "mujoco"):
            msg = f"Physics.kind: expected 'traction' or 'mujoco', found {self.kind!r}"
            raise ValueError(msg)
        if not math.isfinite(self.body.mass) or self.body.mass <= 0:
            msg = f"Physics.body.mass: expected a positive mass [kg], found {self.body.mass}"
            raise ValueError(msg)
