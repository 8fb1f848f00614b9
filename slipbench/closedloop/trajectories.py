"""Reference trajectories and true slip processes, sampled on the controller's time grid.

A reference is given by its wheel speeds ``v_r^ref(t), v_l^ref(t)`` driving a virtual robot
without slip (eq. (3) with i = 0); its poses are integrated exactly with zero-order hold.
Everything here is sampled at ``t_k = k T_m``, k = 0..N-1, and checked against the design box
Gamma: leaving it is a :class:`~slipbench.errors.ConfigError` naming the time and the value.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from slipbench.config.schema import (
    CircleTrajectory,
    ConstantSlip,
    FigureEightTrajectory,
    LineTrajectory,
    PaperSlip,
    PaperTrajectory,
    RandomWalkSlip,
    SinusoidSlip,
    SinusoidTrajectory,
)
from slipbench.design import model
from slipbench.errors import ConfigError

__all__ = [
    "check_in_box",
    "fold_into",
    "reference_poses",
    "reference_wheels",
    "slip_profile",
    "time_grid",
]

#: Slack for the box checks: a value on the bound is inside.
_BOX_ATOL = 1e-12


def time_grid(duration: float, sample_time: float) -> NDArray:
    """Sample times ``t_k = k T_m`` for k = 0..N-1, N = round(duration / T_m); shape (N,)."""
    n = round(duration / sample_time)
    if n < 1:
        msg = f"trajectory.duration {duration:g} s is shorter than one sample of {sample_time:g} s"
        raise ConfigError(msg)
    return np.arange(n) * sample_time


def _sweep(t: NDArray, lo: float, hi: float, periods, span: float = 1.0) -> NDArray:
    """``c + a sin(2 pi t / P_w + phase_w)`` for the right (phase 0) and left (phase pi/2)."""
    c, a = 0.5 * (lo + hi), 0.5 * (hi - lo) * span
    phases = np.array([0.0, 0.5 * np.pi])
    return c + a * np.sin(2 * np.pi * t[:, None] / np.asarray(periods)[None, :] + phases)


def _from_v_omega(v: NDArray, omega: NDArray, wheel_base: float) -> NDArray:
    return np.stack([v + 0.5 * wheel_base * omega, v - 0.5 * wheel_base * omega], axis=-1)


def reference_wheels(trajectory, t: NDArray, wheel_base: float, v_ref_bounds) -> NDArray:
    """Reference wheel speeds ``[v_r^ref, v_l^ref]`` at the times ``t``; shape (N, 2) [m/s].

    Parameters
    ----------
    trajectory
        One of the trajectory models of :mod:`slipbench.config.schema` (``kind`` selects it).
    t : (N,) array
        Sample times [s].
    wheel_base : float
        b [m].
    v_ref_bounds : (2,) array
        The design range of reference wheel speeds (used by ``paper``) [m/s].
    """
    ones = np.ones_like(t)
    if isinstance(trajectory, PaperTrajectory):
        lo, hi = v_ref_bounds
        periods = (trajectory.period_right, trajectory.period_left)
        return _sweep(t, lo, hi, periods, trajectory.span)
    if isinstance(trajectory, LineTrajectory):
        return _from_v_omega(trajectory.speed * ones, 0.0 * ones, wheel_base)
    if isinstance(trajectory, CircleTrajectory):
        if trajectory.radius == 0:
            msg = "trajectory.radius: expected a non-zero radius, found 0"
            raise ConfigError(msg)
        omega = trajectory.speed / trajectory.radius
        return _from_v_omega(trajectory.speed * ones, omega * ones, wheel_base)
    if isinstance(trajectory, FigureEightTrajectory):
        if trajectory.radius <= 0 or trajectory.speed <= 0:
            msg = "trajectory: figure_eight needs speed > 0 and radius > 0, found speed "
            msg += f"{trajectory.speed:g}, radius {trajectory.radius:g}"
            raise ConfigError(msg)
        loop = 2 * np.pi * trajectory.radius / trajectory.speed  # time of one full circle
        sign = np.where(np.floor(t / loop) % 2 == 0, 1.0, -1.0)
        omega = sign * trajectory.speed / trajectory.radius
        return _from_v_omega(trajectory.speed * ones, omega, wheel_base)
    if isinstance(trajectory, SinusoidTrajectory):
        omega = trajectory.omega_amplitude * np.sin(2 * np.pi * t / trajectory.period)
        return _from_v_omega(trajectory.speed * ones, omega, wheel_base)
    msg = f"unknown trajectory {trajectory!r}"
    raise ConfigError(msg)


def reference_poses(ref_wheels: NDArray, sample_time: float, wheel_base: float) -> NDArray:
    """Poses of the slip-free virtual robot driven by ``ref_wheels`` from the origin.

    Returns
    -------
    (N + 1, 3) array
        ``[x_ref, y_ref, theta_ref]`` at ``t_0 .. t_N`` [m, m, rad]; exact under ZOH.
    """
    n = ref_wheels.shape[0]
    vw = model.body_velocity(ref_wheels, np.zeros(2), wheel_base)
    half = 0.5 * vw[:, 1] * sample_time
    theta = np.concatenate([[0.0], np.cumsum(2.0 * half)])
    chord = vw[:, 0] * sample_time * np.sinc(half / np.pi)
    heading = theta[:-1] + half
    poses = np.zeros((n + 1, 3))
    poses[1:, 0] = np.cumsum(chord * np.cos(heading))
    poses[1:, 1] = np.cumsum(chord * np.sin(heading))
    poses[:, 2] = theta
    return poses


def fold_into(x: NDArray, lo: float, hi: float) -> NDArray:
    """Reflect ``x`` into ``[lo, hi]`` (a triangle wave); the identity inside the interval."""
    width = hi - lo
    if width <= 0:
        return np.full_like(x, lo)
    y = np.mod(x - lo, 2 * width)
    return lo + width - np.abs(y - width)


def slip_profile(process, t: NDArray, slip_bounds, increments: NDArray | None = None) -> NDArray:
    """True slips ``[i_r, i_l]`` at the times ``t``.

    Parameters
    ----------
    process
        One of the slip models of :mod:`slipbench.config.schema`.
    t : (N,) array
        Sample times [s].
    slip_bounds : (2,) array
        The design range of slip [-] (``paper`` sweeps it, ``random_walk`` is folded into it).
    increments : (N, n, 2) array, optional
        Standard normal draws per step, run and wheel; needed by ``random_walk`` only.

    Returns
    -------
    (N, 2) array for deterministic processes, (N, n, 2) for ``random_walk``.
    """
    lo, hi = (float(v) for v in slip_bounds)
    if isinstance(process, PaperSlip):
        return _sweep(t, lo, hi, (process.period_right, process.period_left))
    if isinstance(process, ConstantSlip):
        return np.broadcast_to(np.asarray(process.value, dtype=float), (t.size, 2)).copy()
    if isinstance(process, SinusoidSlip):
        mean, amp, per = (
            np.asarray(v, dtype=float) for v in (process.mean, process.amplitude, process.period)
        )
        return mean + amp * np.sin(2 * np.pi * t[:, None] / per)
    if isinstance(process, RandomWalkSlip):
        if increments is None:
            msg = "random_walk slip needs increments"
            raise ValueError(msg)
        dt = float(t[1] - t[0]) if t.size > 1 else 1.0
        start = np.asarray(process.start, dtype=float)
        steps = process.step_std * np.sqrt(dt) * increments
        steps[0] = 0.0  # the walk starts at `start`
        return fold_into(start + np.cumsum(steps, axis=0), lo, hi)
    msg = f"unknown slip process {process!r}"
    raise ConfigError(msg)


def check_in_box(key: str, t: NDArray, values: NDArray, lo: float, hi: float, what: str) -> None:
    """Raise :class:`ConfigError` at the first sample of ``values`` (N, ..., 2) outside [lo, hi].

    The message names ``key``, the time, the wheel and the value.
    """
    bad = (values < lo - _BOX_ATOL) | (values > hi + _BOX_ATOL)
    if not bad.any():
        return
    idx = np.argwhere(bad)[0]
    k, wheel = int(idx[0]), int(idx[-1])
    value = float(values[tuple(idx)])
    side = "right" if wheel == 0 else "left"
    msg = (
        f"{key} leaves the design box at t = {t[k]:.2f} s: {what} of the {side} wheel is "
        f"{value:.4g}, outside [{lo:g}, {hi:g}]"
    )
    raise ConfigError(msg)
