"""A slip estimator run on recorded sensor samples (a ROS 2 bag's raw topics), causally.

A recording gives each sensor's samples at their own stamps; the estimators
(:mod:`.ekf`, :mod:`.interval`) take one :class:`~slipbench.closedloop.sensors.Measurements` per
control sample of ``T_m`` [s].  :func:`measurements` puts the samples on that grid as the
simulated sensors (:func:`~slipbench.closedloop.sensors.sense`) deliver them, and
:func:`replay` runs the estimator over it and holds its estimate onto the log's own times.

The grid: control sample ``k`` is ``[t_k, t_k+1)``, ``t_k = round(k T_m 1e9)`` [ns] from the
log's first time (its first pose), ``k = 0 .. K`` up to the log's last time.  A sensor sample
belongs to the control sample its stamp falls in (the stamp is the time the value describes,
ROS's ``header.stamp``); samples before ``t_0`` or after the grid's end are not used.  Per
control sample:

- *wheel speeds* (encoders, or a ``sensor_msgs/JointState``'s velocities times the wheel
  radius) [m/s]: the mean of the samples in it, as the encoders' count difference is the mean
  rim speed over the sample.  A control sample without one holds the last (zeros before the
  first), and its gyro and speed values are *not used* (no wheel speed to pair them with: the
  estimator only predicts, the interval grows, its guarantee kept);
- *gyro* (yaw rate [rad/s]): the mean of the ``m_k`` samples in it, ``m_k`` the count (the
  EKF's variance ``sigma_g^2 / m_k``); none: stale (``gyro_samples = 0``), the last value held;
- *speed* (forward ground speed [m/s], an odometry's or GNSS's twist): the mean of the samples
  of control sample ``k - L``, delivered with sample ``k`` (``L`` the speed source's latency of
  the estimator's sensors, :attr:`~slipbench.closedloop.sensors.SpeedSource.latency`; the
  stamps say which sample a value describes, ``L`` when it may be used); none: invalid, held.

Causal: the estimate the controllers would use in control sample ``k`` (:func:`replay`) is the
estimator's prediction from the samples of control samples ``0 .. k - 1`` only, available at
``t_k``, exactly as :mod:`.sensing` feeds the closed loop; a log time ``t`` in ``[t_k, t_k+1)``
gets that estimate (held).  So a recording of the simulated sensors replays to the
simulation's own estimates (tested to 1e-12).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop import sensors as sn
from slipbench.closedloop.estimators import sensing
from slipbench.closedloop.estimators.ekf import EkfParams
from slipbench.closedloop.estimators.interval import IntervalParams

__all__ = ["Replayed", "SensorSamples", "control_grid", "measurements", "replay"]


@dataclass(frozen=True)
class SensorSamples:
    """A recording's sensor samples, each at its own stamp.

    Attributes
    ----------
    wheel_t : (n_w,) int64 array
        Stamps of the wheel speeds [ns], from the log's first time (may be negative).
    wheel : (n_w, 2) array
        Rim speeds [m/s], right and left.
    gyro_t : (n_g,) int64 array or None
        Stamps of the yaw rates [ns]; None: no gyro.
    gyro : (n_g,) array or None
        Yaw rates [rad/s].
    speed_t : (n_s,) int64 array or None
        Stamps of the forward ground speeds [ns]; None: no speed source.
    speed : (n_s,) array or None
        Forward ground speeds [m/s].
    """

    wheel_t: NDArray
    wheel: NDArray
    gyro_t: NDArray | None = None
    gyro: NDArray | None = None
    speed_t: NDArray | None = None
    speed: NDArray | None = None


@dataclass(frozen=True)
class Replayed:
    """An estimator's output on a recording, on the log's times.

    Attributes
    ----------
    estimate : (n, 2) array
        The estimate the controllers would use at each log time, clipped into the design box
        as the closed loop clips it [-].
    bound : (n, 2) array
        Its error bound on that sample's slip [-] (``inf``: void, an interval whose
        assumptions broke).
    unclipped : (n, 2) array
        The estimate before the design-box clip [-].
    samples : int
        K + 1, the control samples of the grid.
    without_wheels : int
        Control samples 0 .. K - 1 without a wheel speed (their gyro and speed not used).
    """

    estimate: NDArray
    bound: NDArray
    unclipped: NDArray
    samples: int
    without_wheels: int


def control_grid(span_ns: int, sample_time: float) -> NDArray:
    """The starts ``t_k = round(k T_m 1e9)`` [ns] of the control samples ``k = 0 .. K`` whose
    start is at or before ``span_ns`` (the log's last time from its first), and the end of the
    last, ``t_K+1``: (K + 2,) int64."""
    T = float(sample_time)
    K = int(np.floor(span_ns * 1e-9 / T + 1e-9))
    edges = np.rint(np.arange(K + 2) * T * 1e9).astype(np.int64)
    if edges[K] > span_ns:  # rounding put t_K past the end
        edges = edges[:-1]
    return edges


def _binned(t: NDArray, values: NDArray, edges: NDArray) -> tuple[NDArray, NDArray]:
    """The mean of ``values`` (n, ...) per control sample of ``edges`` (K + 2,), and the count
    of samples in each (K + 1,); the mean is NaN where the count is 0."""
    k = np.searchsorted(edges, t, side="right") - 1
    inside = (k >= 0) & (k < edges.size - 1)
    k, v = k[inside], np.asarray(values, dtype=float)[inside]
    bins = edges.size - 1
    count = np.bincount(k, minlength=bins)
    flat = v.reshape(v.shape[0], -1)
    sums = np.stack(
        [np.bincount(k, weights=flat[:, j], minlength=bins) for j in range(flat.shape[1])],
        axis=-1,
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = sums / count[:, None]
    return mean.reshape((bins, *v.shape[1:])), count


def _held(mean: NDArray, count: NDArray) -> NDArray:
    """``mean`` with the bins of count 0 holding the last bin that had samples (zeros before
    the first)."""
    last = np.maximum.accumulate(np.where(count > 0, np.arange(count.size), -1))
    seen = (last >= 0).reshape(-1, *([1] * (mean.ndim - 1)))
    return np.where(seen, mean[np.maximum(last, 0)], 0.0)


def measurements(samples: SensorSamples, edges: NDArray, latency: int) -> list[sn.Measurements]:
    """The :class:`~slipbench.closedloop.sensors.Measurements` of the control samples
    ``0 .. K - 1`` of the grid ``edges`` (:func:`control_grid`), one run (module docstring)."""
    bins = edges.size - 1
    K = bins - 1  # the estimate of sample K needs the measurements of 0 .. K - 1
    wheel_mean, wheel_count = _binned(samples.wheel_t, samples.wheel, edges)
    wheels = _held(wheel_mean, wheel_count)
    has_wheels = wheel_count > 0
    if samples.gyro_t is None:
        gyro, gyro_count = np.zeros(bins), np.zeros(bins, dtype=np.int64)
    else:
        g_mean, gyro_count = _binned(samples.gyro_t, samples.gyro, edges)
        gyro_count = np.where(has_wheels, gyro_count, 0)
        gyro = _held(g_mean, gyro_count)
    if samples.speed_t is None:
        speed_mean, speed_count = np.zeros(bins), np.zeros(bins, dtype=np.int64)
    else:
        speed_mean, speed_count = _binned(samples.speed_t, samples.speed, edges)
        speed_count = np.where(has_wheels, speed_count, 0)
    L = int(latency)
    # the speed delivered with sample k: sample k - L's (invalid for k < L), held when invalid
    keep = max(bins - L, 0)
    late_count = np.concatenate([np.zeros(L, dtype=np.int64), speed_count[:keep]])[:bins]
    late_mean = np.concatenate([np.zeros(L), speed_mean[:keep]])[:bins]
    speed = _held(late_mean, late_count)
    return [
        sn.Measurements(
            sample=k,
            encoder_speed=wheels[k][None, :],
            gyro=gyro[k : k + 1],
            gyro_samples=int(gyro_count[k]),
            speed=speed[k : k + 1],
            speed_valid=np.array([late_count[k] > 0]),
            speed_samples=int(late_count[k]),
        )
        for k in range(K)
    ]


def replay(
    params: EkfParams | IntervalParams,
    sensors: sn.Sensors,
    samples: SensorSamples,
    times_ns: NDArray,
    slip_box: tuple[float, float],
) -> Replayed:
    """Run the estimator of ``params`` over a recording and hold its estimate onto the log.

    Parameters
    ----------
    params : EkfParams or IntervalParams
        The estimator (``slipbench.export.estimatordata.estimator_data`` of a config).
    sensors : Sensors
        Its sensors: the sample time T_m [s] and the speed source's latency L [samples].
    samples : SensorSamples
        The recording, stamps from the log's first time.
    times_ns : (n,) int64 array
        The log's times [ns] from its first (the pose topic's), increasing, ``times_ns[0] = 0``.
    slip_box : (float, float)
        ``design.slip`` [-]: the estimate is clipped into it, as the closed loop clips it.

    Returns
    -------
    Replayed
        Per log time, the causal estimate and its bound (module docstring).
    """
    times_ns = np.asarray(times_ns, dtype=np.int64)
    edges = control_grid(int(times_ns[-1]), sensors.sample_time)
    ms = measurements(samples, edges, sensors.speed_source.latency)
    first = sensing.start(params, sensors, 1)
    bins = edges.size - 1
    est = np.empty((bins, 2))
    bound = np.empty((bins, 2))
    est[0], bound[0] = first.estimate[0], first.bound[0]
    state = first.state
    for m in ms:  # one sample after the other: each estimate is the previous sample's step
        state, e, b = sensing.absorb(params, state, m)
        est[m.sample + 1], bound[m.sample + 1] = e[0], b[0]
    at = np.clip(np.searchsorted(edges[:-1], times_ns, side="right") - 1, 0, bins - 1)
    lo, hi = slip_box
    raw = est[at]
    _, wheel_count = _binned(samples.wheel_t, samples.wheel, edges)
    return Replayed(
        estimate=np.clip(raw, lo, hi),
        bound=bound[at],
        unclipped=raw,
        samples=bins,
        without_wheels=int((wheel_count[: bins - 1] == 0).sum()),
    )
