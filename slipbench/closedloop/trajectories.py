"""Reference trajectories and true slip processes, sampled on the controller's time grid.

A reference is given by its wheel speeds ``v_r^ref(t), v_l^ref(t)`` driving a virtual robot
without slip (eq. (3) with i = 0); its poses are integrated exactly with zero-order hold.
Everything here is sampled at ``t_k = k T_m``, k = 0..N-1, and checked against the design box
Gamma: leaving it is a :class:`~slipbench.errors.ConfigError` naming the time and the value.

Each trajectory kind and slip process is a frozen parameter model (the config section) plus a
sampler registered in :data:`TRAJECTORY_KINDS` / :data:`SLIP_KINDS`; the config's tagged unions
are built from these registries, so a new kind touches this module only.  Samplers take plain
numbers (the model's fields as keywords), not config objects.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field, field_validator

from slipbench.design import model
from slipbench.design.model import wheels_from_v_omega
from slipbench.errors import ConfigError
from slipbench.fields import Duration, NonNegative, Number, Pair, Period, Positive, StrictModel

__all__ = [
    "SLIP_KINDS",
    "TRAJECTORY_KINDS",
    "Kind",
    "check_in_box",
    "duration_of",
    "fold_into",
    "notes_of",
    "reference_poses",
    "reference_wheels",
    "slip_profile",
    "time_grid",
]

#: Slack for the box checks: a value on the bound is inside.
_BOX_ATOL = 1e-12


@dataclass(frozen=True)
class Kind:
    """A registered trajectory kind or slip process.

    ``sample(t, *context, **params)``: for a trajectory ``context`` is ``(wheel_base,
    v_ref_bounds)`` (and the keyword ``wheel_radius``, None when the config has none) and the
    result (N, 2) reference wheel speeds [m/s]; for a slip process it is ``(slip_bounds,
    increments)`` and the result (N, 2) slips, or (N, n, 2) when ``per_run``.  ``duration``
    and ``notes`` (``**params`` -> float, tuple of str): a recorded reference's length and
    what reading it had to assume.
    """

    name: str
    model: type[BaseModel]
    sample: Callable[..., NDArray]
    per_run: bool = False
    duration: Callable[..., float] | None = None
    notes: Callable[..., tuple[str, ...]] | None = None


TRAJECTORY_KINDS: dict[str, Kind] = {}
SLIP_KINDS: dict[str, Kind] = {}


def _register(
    table: dict[str, Kind],
    params: type[BaseModel],
    *,
    per_run: bool = False,
    duration: Callable[..., float] | None = None,
    notes: Callable[..., tuple[str, ...]] | None = None,
):
    name = params.model_fields["kind"].annotation.__args__[0]

    def wrap(fn: Callable[..., NDArray]) -> Callable[..., NDArray]:
        table[name] = Kind(name, params, fn, per_run, duration, notes)
        return fn

    return wrap


def _params(section: BaseModel) -> dict:
    return {k: v for k, v in section.model_dump().items() if k != "kind"}


#: The most samples of one run (10^6 s at 10 Hz; its traces alone take ~1 GB).
MAX_STEPS = 10_000_000


def time_grid(duration: float, sample_time: float) -> NDArray:
    """Sample times ``t_k = k T_m`` for k = 0..N-1, N = round(duration / T_m); shape (N,);
    at most :data:`MAX_STEPS` samples (checked before any array is made)."""
    with np.errstate(over="ignore"):
        ratio = float(duration) / float(sample_time)
    if not ratio <= MAX_STEPS:
        msg = (
            f"trajectory.duration {duration:g} s is {ratio:.3g} samples of {sample_time:g} s, "
            f"more than {MAX_STEPS} (one run's traces would not fit in memory): shorten it"
        )
        raise ConfigError(msg)
    n = round(ratio)
    if n < 1:
        msg = f"trajectory.duration {duration:g} s is shorter than one sample of {sample_time:g} s"
        raise ConfigError(msg)
    return np.arange(n) * sample_time


def _sweep(t: NDArray, lo: float, hi: float, periods, span: float = 1.0) -> NDArray:
    """``c + a sin(2 pi t / P_w + phase_w)`` for the right (phase 0) and left (phase pi/2)."""
    c, a = 0.5 * (lo + hi), 0.5 * (hi - lo) * span
    phases = np.array([0.0, 0.5 * np.pi])
    return c + a * np.sin(2 * np.pi * t[:, None] / np.asarray(periods)[None, :] + phases)


# ---------------------------------------------------------------------------- trajectories


class PaperTrajectory(StrictModel):
    """Both reference wheel speeds sweep the full design range ``design.wheel_speed_ref``.

    ``v_w^ref(t) = c + a sin(2 pi t / period_w + phase_w)`` with c, a the centre and half-width
    of the range (``span`` = 1 uses all of it), right phase 0, left phase pi/2.
    """

    kind: Literal["paper"]
    duration: Duration = Field(60.0, description="Length of the experiment [s].")
    period_right: Period = Field(20.0, description="Period of v_r^ref [s].")
    period_left: Period = Field(13.0, description="Period of v_l^ref [s].")
    span: float = Field(
        1.0, strict=True, gt=0, le=1, description="Fraction of the design range swept [-]."
    )


@_register(TRAJECTORY_KINDS, PaperTrajectory)
def _paper_wheels(t, wheel_base, v_ref_bounds, *, period_right, period_left, span, **_):
    lo, hi = v_ref_bounds
    return _sweep(t, lo, hi, (period_right, period_left), span)


class LineTrajectory(StrictModel):
    """A straight line at constant speed."""

    kind: Literal["line"]
    duration: Duration = Field(60.0, description="Length of the experiment [s].")
    speed: Number = Field(1.0, description="Reference speed v_ref [m/s].")


@_register(TRAJECTORY_KINDS, LineTrajectory)
def _line_wheels(t, wheel_base, v_ref_bounds, *, speed, **_):
    ones = np.ones_like(t)
    return wheels_from_v_omega(speed * ones, 0.0 * ones, wheel_base)


class CircleTrajectory(StrictModel):
    """A circle at constant speed; positive radius turns left (counter-clockwise)."""

    kind: Literal["circle"]
    duration: Duration = Field(60.0, description="Length of the experiment [s].")
    speed: Number = Field(1.0, description="Reference speed v_ref [m/s].")
    radius: Number = Field(2.0, description="Signed turn radius [m].")


@_register(TRAJECTORY_KINDS, CircleTrajectory)
def _circle_wheels(t, wheel_base, v_ref_bounds, *, speed, radius, **_):
    if radius == 0:
        msg = "trajectory.radius: expected a non-zero radius, found 0"
        raise ConfigError(msg)
    ones = np.ones_like(t)
    return wheels_from_v_omega(speed * ones, speed / radius * ones, wheel_base)


class FigureEightTrajectory(StrictModel):
    """Two tangent circles of equal radius, driven alternately left and right."""

    kind: Literal["figure_eight"]
    duration: Duration = Field(60.0, description="Length of the experiment [s].")
    speed: Number = Field(1.0, description="Reference speed v_ref [m/s].")
    radius: Number = Field(2.0, description="Radius of each loop [m] (> 0).")


@_register(TRAJECTORY_KINDS, FigureEightTrajectory)
def _figure_eight_wheels(t, wheel_base, v_ref_bounds, *, speed, radius, **_):
    if radius <= 0 or speed <= 0:
        msg = "trajectory: figure_eight needs speed > 0 and radius > 0, found speed "
        msg += f"{speed:g}, radius {radius:g}"
        raise ConfigError(msg)
    loop = 2 * np.pi * radius / speed  # time of one full circle
    sign = np.where(np.floor(t / loop) % 2 == 0, 1.0, -1.0)
    return wheels_from_v_omega(speed * np.ones_like(t), sign * speed / radius, wheel_base)


class SinusoidTrajectory(StrictModel):
    """Constant speed with a sinusoidal turn rate: a slalom."""

    kind: Literal["sinusoid"]
    duration: Duration = Field(60.0, description="Length of the experiment [s].")
    speed: Number = Field(1.0, description="Reference speed v_ref [m/s].")
    omega_amplitude: Number = Field(0.5, description="Amplitude of omega_ref [rad/s].")
    period: Period = Field(10.0, description="Period of omega_ref [s].")


@_register(TRAJECTORY_KINDS, SinusoidTrajectory)
def _sinusoid_wheels(t, wheel_base, v_ref_bounds, *, speed, omega_amplitude, period, **_):
    omega = omega_amplitude * np.sin(2 * np.pi * t / period)
    return wheels_from_v_omega(speed * np.ones_like(t), omega, wheel_base)


class CsvTrajectory(StrictModel):
    """A recorded or planned reference from a CSV file: columns ``t,v_r_ref,v_l_ref`` (wheel
    speeds [s, m/s, m/s]) or ``t,x,y`` (a path [s, m, m], smoothed by a spline; heading and
    speeds from its derivatives), resampled at T_m.  See :mod:`slipbench.closedloop.recorded`."""

    kind: Literal["csv"]
    path: str = Field(
        min_length=1,
        description="The CSV file, relative to the config file's folder (a header row is "
        "required; '#' comments and extra columns are allowed).",
    )
    duration: Duration | None = Field(
        None, description="Length of the experiment [s]; default: the time the file covers."
    )


def _csv_duration(*, path, duration, **_) -> float:
    from slipbench.closedloop.recorded import read_table, span

    covered = span(read_table(path))
    if duration is None:
        return covered
    if duration > covered + 1e-9:
        msg = f"trajectory.duration {duration:g} s is longer than {path} covers ({covered:g} s)"
        raise ConfigError(msg)
    return duration


@_register(TRAJECTORY_KINDS, CsvTrajectory, duration=_csv_duration)
def _csv_wheels(t, wheel_base, v_ref_bounds, *, path, **_):
    from slipbench.closedloop.recorded import read_table, reference_from_table

    return reference_from_table(read_table(path), t, wheel_base)


class RosbagTrajectory(StrictModel):
    """A recorded or planned reference from a ROS 2 bag (rosbag2 directory, ``.mcap`` or
    ``.db3``): a pose topic (``nav_msgs/msg/Odometry``, ``geometry_msgs/msg/PoseStamped`` or
    ``PoseWithCovarianceStamped``) or one ``nav_msgs/msg/Path``, turned into a reference as a
    ``t,x,y`` CSV is; or a ``sensor_msgs/msg/JointState``, velocity [rad/s] x
    ``robot.wheel_radius`` -> v_r_ref, v_l_ref as a wheel CSV is.  Time from the header stamps
    (the receive time when they are all zero).  See :mod:`slipbench.bags.read`."""

    kind: Literal["rosbag"]
    path: str = Field(
        min_length=1,
        description="The bag: a rosbag2 directory (metadata.yaml), or a .mcap or .db3 file, "
        "relative to the config file's folder.",
    )
    topic: str = Field(min_length=1, description="The topic of the reference, e.g. /odom.")
    joints: tuple[str, str] | None = Field(
        None,
        description="JointState only: the [right, left] joint names; default: the first two "
        "of the message.",
    )
    speed: Positive | None = Field(
        None,
        description="Path only: time the path by its arc length / speed [m/s] (needed when "
        "its poses' stamps are zero; replaces them otherwise).",
    )

    @field_validator("joints")
    @classmethod
    def _two_joints(cls, value: tuple[str, str] | None) -> tuple[str, str] | None:
        if value is not None and value[0] == value[1]:  # one joint read as both wheels
            msg = "two different joint names [right, left]"
            raise ValueError(msg)
        return value

    start: NonNegative = Field(
        0.0, description="Start of the window [s] from the topic's first message."
    )
    duration: Duration | None = Field(
        None, description="Length of the experiment [s]; default: the rest of the topic."
    )


def _bag_window(*, path, topic, joints, speed, start, duration, **_) -> dict:
    return {
        "joints": None if joints is None else tuple(joints),
        "speed": speed,
        "start": start,
        "duration": duration,
    }


def _rosbag_duration(**params) -> float:
    from slipbench.bags import reference_span

    covered = reference_span(params["path"], params["topic"], **_bag_window(**params))
    duration = params["duration"]
    return covered if duration is None else float(duration)


def _rosbag_notes(**params) -> tuple[str, ...]:
    from slipbench.bags import reference_notes

    return reference_notes(params["path"], params["topic"], **_bag_window(**params))


@_register(TRAJECTORY_KINDS, RosbagTrajectory, duration=_rosbag_duration, notes=_rosbag_notes)
def _rosbag_wheels(t, wheel_base, v_ref_bounds, *, wheel_radius=None, **params):
    from slipbench.bags import reference_table
    from slipbench.closedloop.recorded import reference_from_table

    window = _bag_window(**params)
    table = reference_table(params["path"], params["topic"], **window, wheel_radius=wheel_radius)
    return reference_from_table(table, t, wheel_base)


def duration_of(trajectory: BaseModel) -> float:
    """The experiment's length [s]: ``trajectory.duration``, or what the kind says (a recorded
    reference: the time its file covers)."""
    kind = TRAJECTORY_KINDS[trajectory.kind]
    if kind.duration is not None:
        return kind.duration(**_params(trajectory))
    return float(trajectory.duration)


def notes_of(trajectory: BaseModel) -> tuple[str, ...]:
    """What reading a recorded reference had to assume (e.g. a bag's receive times for its
    zero stamps), one line each, for the caller to print; () for the other kinds."""
    kind = TRAJECTORY_KINDS[trajectory.kind]
    return () if kind.notes is None else tuple(kind.notes(**_params(trajectory)))


def reference_wheels(
    trajectory: BaseModel,
    t: NDArray,
    wheel_base: float,
    v_ref_bounds,
    wheel_radius: float | None = None,
) -> NDArray:
    """Reference wheel speeds ``[v_r^ref, v_l^ref]`` at the times ``t``; shape (N, 2) [m/s].

    Parameters
    ----------
    trajectory
        A trajectory section (one of the models of :data:`TRAJECTORY_KINDS`).
    t : (N,) array
        Sample times [s].
    wheel_base : float
        b [m].
    v_ref_bounds : (2,) array
        The design range of reference wheel speeds (used by ``paper``) [m/s].
    wheel_radius : float, optional
        ``robot.wheel_radius`` [m] (used by a ``rosbag`` JointState reference).
    """
    kind = TRAJECTORY_KINDS[trajectory.kind]
    params = _params(trajectory)
    return kind.sample(t, wheel_base, v_ref_bounds, wheel_radius=wheel_radius, **params)


def reference_poses(
    ref_wheels: NDArray, sample_time: float | NDArray, wheel_base: float
) -> NDArray:
    """Poses of the slip-free virtual robot driven by ``ref_wheels`` from the origin.

    Parameters
    ----------
    ref_wheels : (N, 2) array
        Reference wheel speeds of the N steps [m/s].
    sample_time : float or (N,) array
        T_m, or each step's length (a recorded log's own steps) [s].
    wheel_base : float
        b [m].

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


# ---------------------------------------------------------------------------- slip processes


class PaperSlip(StrictModel):
    """Both true slips sweep the full design range ``design.slip`` (the paper's Fig. 4b).

    ``i_w(t) = c + a sin(2 pi t / period_w + phase_w)``, right phase 0, left phase pi/2.
    """

    kind: Literal["paper"]
    period_right: Period = Field(17.0, description="Period of i_r [s].")
    period_left: Period = Field(23.0, description="Period of i_l [s].")


@_register(SLIP_KINDS, PaperSlip)
def _paper_slip(t, slip_bounds, increments, *, period_right, period_left):
    lo, hi = (float(v) for v in slip_bounds)
    return _sweep(t, lo, hi, (period_right, period_left))


class ConstantSlip(StrictModel):
    """Constant true slips."""

    kind: Literal["constant"]
    value: Pair = Field((0.2, 0.2), description="[i_r, i_l] [-].")


@_register(SLIP_KINDS, ConstantSlip)
def _constant_slip(t, slip_bounds, increments, *, value):
    return np.broadcast_to(np.asarray(value, dtype=float), (t.size, 2)).copy()


class SinusoidSlip(StrictModel):
    """``i_w(t) = mean_w + amplitude_w sin(2 pi t / period_w)``."""

    kind: Literal["sinusoid"]
    mean: Pair = Field((0.2, 0.2), description="[i_r, i_l] means [-].")
    amplitude: Pair = Field((0.1, 0.1), description="[i_r, i_l] amplitudes [-].")
    period: tuple[Period, Period] = Field((20.0, 30.0), description="[i_r, i_l] periods [s].")


@_register(SLIP_KINDS, SinusoidSlip)
def _sinusoid_slip(t, slip_bounds, increments, *, mean, amplitude, period):
    mean, amp, per = (np.asarray(v, dtype=float) for v in (mean, amplitude, period))
    return mean + amp * np.sin(2 * np.pi * t[:, None] / per)


class RandomWalkSlip(StrictModel):
    """A random walk per run and wheel, folded (reflected) into the design slip range."""

    kind: Literal["random_walk"]
    start: Pair = Field((0.2, 0.2), description="[i_r, i_l] at t = 0 [-].")
    step_std: NonNegative = Field(0.02, description="Diffusion: std of the change per sqrt(s).")


@_register(SLIP_KINDS, RandomWalkSlip, per_run=True)
def _random_walk_slip(t, slip_bounds, increments, *, start, step_std):
    if increments is None:
        msg = "random_walk slip needs increments"
        raise ValueError(msg)
    lo, hi = (float(v) for v in slip_bounds)
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    steps = step_std * np.sqrt(dt) * increments
    steps[0] = 0.0  # the walk starts at `start`
    return fold_into(np.asarray(start, dtype=float) + np.cumsum(steps, axis=0), lo, hi)


def slip_profile(
    kind: str, params: dict, t: NDArray, slip_bounds, increments: NDArray | None = None
) -> NDArray:
    """True slips ``[i_r, i_l]`` at the times ``t``.

    Parameters
    ----------
    kind : str
        A key of :data:`SLIP_KINDS`.
    params : dict
        The process's parameters (its section without ``kind``).
    t : (N,) array
        Sample times [s].
    slip_bounds : (2,) array
        The design range of slip [-] (``paper`` sweeps it, ``random_walk`` is folded into it).
    increments : (N, n, 2) array, optional
        Standard normal draws per step, run and wheel; needed by ``random_walk`` only.

    Returns
    -------
    (N, 2) array for deterministic processes, (N, n, 2) for per-run ones (``random_walk``).
    """
    return SLIP_KINDS[kind].sample(t, slip_bounds, increments, **params)


def slip_section_params(section: BaseModel) -> tuple[str, dict]:
    """``(kind, params)`` of a slip section, the plain data :func:`slip_profile` takes."""
    return section.kind, _params(section)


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
