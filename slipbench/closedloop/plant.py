"""The plant's imperfections: loop delay, motor lag, acceleration ramp and model error.

The ideal plant of the paper delivers the wheel speed commanded at sample ``k`` at once, exactly,
for the whole sample, on a robot whose wheel base and wheel radii are the design's.
:class:`PlantModel` describes how a real robot departs from it; its defaults are that ideal
plant, and with them both closed loops (:func:`slipbench.closedloop.simulate.simulate` and the
compiled kernel) give today's traces bit for bit.  **The certificate covers none of these
imperfections**: mu, E(P) and the state box are statements about the ideal plant.

Per sample ``k`` the chain from the law to the pose is, in this order:

1. *law*: the controller's wheel command ``c_k`` (``Traces.cmd``);
2. *delay* ``d`` (``robot.input_delay``): the command applied at sample ``k`` is ``c_(k-d)``;
   the first ``d`` samples apply the reference wheel speeds ``v_ref,k`` of their own sample;
3. *ramp* ``a`` (``robot.max_wheel_accel``): the command moves by at most ``a T_m`` from the
   speed applied at the previous sample (the motor driver's ramp; the speed "applied" before
   sample 0 is ``clip(v_ref,0, 0, v^M)``);
4. *saturation* to ``[0, v^M]``: the result is the applied speed ``w_k`` (``Traces.wheels``).
   The ramp acts before the saturation, and is kept by it: the previous applied speed lies in
   ``[0, v^M]``, so clipping never moves ``w_k`` further from it, and ``|w_k - w_(k-1)| <= a
   T_m`` holds for the applied speeds;
5. *model error, radius* ``eps_r, eps_l`` (``simulation.model_error.wheel_radius``): a wheel
   whose radius is ``(1 + eps)`` times the design's delivers ``(1 + eps)`` times the rim speed
   the controller believes it commands, so the motor's target is ``s w_k`` with
   ``s = 1 + eps``.  The scale is constant and the lag below is linear, so scaling the lag's
   target (as done here) is the same as scaling its output ("motor lag, then radius scale");
   the lag's state is then the delivered rim speed itself, which ``trace.csv`` records;
6. *motor lag* ``tau`` (``robot.motor_time_constant``): each wheel's rim speed ``m`` follows
   its target as a first-order lag, solved exactly within the sample, ``m(t) = s w_k +
   (m(t_k) - s w_k) exp(-(t - t_k)/tau)``; ``tau = 0`` delivers the target at once.  The rim
   speeds at ``t_0`` are the targets of the reference speeds, ``s clip(v_ref,0, 0, v^M)`` (the
   robot is moving with the reference when the run starts);
7. *kinematics* (3) with the true slip and the plant's wheel base ``(1 + eps_b) b``
   (``simulation.model_error.wheel_base``), integrated in ``S`` sub-steps of ``h = T_m / S``
   (``simulation.substeps``): each sub-step is the exact arc of the sub-step's mean rim speeds,
   ``mean = s w_k + (m_j - s w_k) (tau/h) (1 - exp(-h/tau))`` (the exact mean of the lag over
   the sub-step), so the heading is exact and the position is exact up to the change of the
   curvature within a sub-step.  With ``tau = 0`` and ``S = 1`` this is today's exact arc.

Every controller (the LTV, Canudas and LMI laws alike) keeps believing the design's b and
radii: the reference poses are those of the design's robot, and the laws get the design's b.
``Traces.motor`` (``v_r_motor``, ``v_l_motor`` in ``trace.csv``) holds the delivered rim
speeds ``m`` at the *end* of each sample, so that a run can be replayed from its own trace:
:func:`replay_poses` recomputes the poses from ``wheels``, ``motor`` and ``slip``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.design import model

__all__ = ["LAG_SUBSTEPS", "PlantModel", "advance", "lag_substep", "replay_poses", "sample_mean"]

#: Sub-steps per sample when ``simulation.substeps`` is absent and the motor lags (tau > 0);
#: without lag (tau = 0) the default is 1, today's exact arc.  Measured (adaptive law, tau =
#: T_m/2 and 2 T_m, the paper config, turtlebot3_burger and jackal): the largest position
#: difference against 512 sub-steps over a run, per metre travelled, is <= 2.5e-5 with one
#: sub-step and <= 1.6e-6 with four; it falls as 1/S^2.
LAG_SUBSTEPS = 4


@dataclass(frozen=True)
class PlantModel:
    """How the simulated robot departs from the design's ideal plant (the defaults: not at all).

    Attributes
    ----------
    input_delay : int
        d [samples]: the command computed at sample k is applied from sample k + d.
    motor_time_constant : float
        tau [s] of each wheel's first-order lag; 0: none.
    max_wheel_accel : float
        a [m/s^2] of the driver's ramp; ``inf``: none.
    wheel_base_error : float
        eps_b: the plant's wheel base is ``(1 + eps_b) b``, |eps_b| < 1.
    wheel_radius_error : (float, float)
        (eps_r, eps_l): each wheel delivers ``(1 + eps)`` times its rim speed, |eps| < 1.
    substeps : int
        Sub-steps of the pose integration per sample (>= 1).
    """

    input_delay: int = 0
    motor_time_constant: float = 0.0
    max_wheel_accel: float = math.inf
    wheel_base_error: float = 0.0
    wheel_radius_error: tuple[float, float] = (0.0, 0.0)
    substeps: int = 1

    @classmethod
    def of(
        cls,
        *,
        input_delay: int = 0,
        motor_time_constant: float = 0.0,
        max_wheel_accel: float | None = None,
        wheel_base_error: float = 0.0,
        wheel_radius_error=(0.0, 0.0),
        substeps: int | None = None,
    ) -> PlantModel:
        """The plant of the config's keys: ``max_wheel_accel`` None is no ramp, ``substeps``
        None is 1 without lag and :data:`LAG_SUBSTEPS` with it."""
        tau = float(motor_time_constant)
        if substeps is None:
            substeps = LAG_SUBSTEPS if tau > 0.0 else 1
        return cls(
            input_delay=int(input_delay),
            motor_time_constant=tau,
            max_wheel_accel=math.inf if max_wheel_accel is None else float(max_wheel_accel),
            wheel_base_error=float(wheel_base_error),
            wheel_radius_error=(float(wheel_radius_error[0]), float(wheel_radius_error[1])),
            substeps=int(substeps),
        )

    @property
    def ideal(self) -> bool:
        """True for the design's plant (every imperfection off, one sub-step)."""
        return self == PlantModel()

    @property
    def lags(self) -> bool:
        return self.motor_time_constant > 0.0

    @property
    def ramps(self) -> bool:
        return math.isfinite(self.max_wheel_accel)

    def ramp(self, sample_time: float) -> float:
        """The largest change of the applied speed per sample, ``a T_m`` [m/s] (inf: none)."""
        return self.max_wheel_accel * sample_time if self.ramps else math.inf

    def wheel_scale(self) -> NDArray:
        """``(1 + eps_r, 1 + eps_l)``: delivered over believed rim speed."""
        return 1.0 + np.asarray(self.wheel_radius_error, dtype=float)

    def wheel_base(self, design_wheel_base: float) -> float:
        """The plant's b = (1 + eps_b) b_design [m]."""
        return (1.0 + self.wheel_base_error) * float(design_wheel_base)

    def lag(self, sample_time: float) -> tuple[float, float]:
        """``(q, g)`` of one sub-step ``h = T_m / S``: the lag's decay ``q = exp(-h/tau)`` and
        the weight of its start in the sub-step's mean, ``g = (tau/h)(1 - q)``; (0, 0) without
        lag (the target is delivered at once).  Computed once, in Python, for both engines."""
        if not self.lags:
            return 0.0, 0.0
        r = (sample_time / self.substeps) / self.motor_time_constant
        return math.exp(-r), -math.expm1(-r) / r

    def initial_motor(self, ref_wheels0: NDArray, max_wheel_speed: float) -> NDArray:
        """The delivered rim speeds at t_0: ``s clip(v_ref,0, 0, v^M)``, shape (2,)."""
        return np.clip(np.asarray(ref_wheels0, dtype=float), 0.0, max_wheel_speed) * (
            self.wheel_scale()
        )


def advance(
    pose: NDArray,
    target: NDArray,
    motor: NDArray,
    slip: NDArray,
    wheel_base: float,
    sample_time: float,
    substeps: int,
    lag: tuple[float, float] | None,
) -> tuple[NDArray, NDArray]:
    """One sample of the plant from the motor target on: the lag and the kinematics (3).

    Parameters
    ----------
    pose : (..., 3) array
        Pose at the start of the sample.
    target : (..., 2) array
        ``s w_k``: the applied wheel speeds times the radius scale [m/s].
    motor : (..., 2) array
        Delivered rim speeds at the start of the sample (ignored without lag).
    slip : (..., 2) array
        True slip over the sample.
    wheel_base, sample_time : float
        The plant's b [m] and T_m [s].
    substeps : int
        S >= 1.
    lag : (q, g) or None
        :meth:`PlantModel.lag`; None: no lag.

    Returns
    -------
    (pose, motor)
        The pose and the delivered rim speeds at the end of the sample.
    """
    if substeps == 1 and lag is None:  # the ideal plant's one exact arc (today's arithmetic)
        return model.zoh_step(pose, target, slip, wheel_base, sample_time), target
    h = sample_time / substeps
    for _ in range(substeps):
        mean, motor = lag_substep(target, motor, lag)
        pose = model.zoh_step(pose, mean, slip, wheel_base, h)
    return pose, motor


def lag_substep(
    target: NDArray, motor: NDArray, lag: tuple[float, float] | None
) -> tuple[NDArray, NDArray]:
    """The rim speeds of one sub-step of the motor lag: ``(mean, end)``, its exact mean over
    the sub-step and its value at the sub-step's end, from the rim speeds ``motor`` at its
    start towards ``target`` (any equal shapes) [m/s]; both ``target`` without lag (None)."""
    if lag is None:
        return target, target
    q, g = lag
    gap = motor - target
    return target + gap * g, target + gap * q


def sample_mean(
    target: NDArray, motor: NDArray, lag: tuple[float, float] | None, substeps: int
) -> NDArray:
    """The delivered rim speeds' mean over a sample [m/s] (any equal shapes): the mean of the
    sub-steps' exact means of :func:`lag_substep`, from ``motor`` at the sample's start
    towards ``target``, as :func:`advance` drives the pose; ``target`` itself without lag."""
    if lag is None:
        return target
    total = np.zeros_like(target)
    for _ in range(substeps):
        mean, motor = lag_substep(target, motor, lag)
        total = total + mean
    return total / substeps


def replay_poses(
    pose0: NDArray,
    wheels: NDArray,
    motor: NDArray,
    slip: NDArray,
    plant: PlantModel,
    design_wheel_base: float,
    sample_time: float,
    motor0: NDArray,
) -> NDArray:
    """Recompute a run's poses from its own trace: the applied speeds, the delivered rim speeds
    and the slip (what ``trace.csv`` holds), and the plant's keys.

    With lag, each sample's lag starts from the previous sample's recorded ``motor`` (``motor0``
    for sample 0: :meth:`PlantModel.initial_motor`) and runs towards ``s wheels``; the recorded
    end of sample is checked by the caller against ``motor``.

    Parameters
    ----------
    pose0 : (3,) array
    wheels, motor, slip : (N, 2) arrays
    plant : PlantModel
    design_wheel_base, sample_time : float
    motor0 : (2,) array

    Returns
    -------
    (N + 1, 3) array
    """
    lag = plant.lag(sample_time) if plant.lags else None
    scale = plant.wheel_scale()
    b = plant.wheel_base(design_wheel_base)
    out = np.empty((wheels.shape[0] + 1, 3))
    out[0] = pose0
    start = np.asarray(motor0, dtype=float)
    for k in range(wheels.shape[0]):
        out[k + 1], _ = advance(
            out[k], wheels[k] * scale, start, slip[k], b, sample_time, plant.substeps, lag
        )
        start = motor[k]
    return out
