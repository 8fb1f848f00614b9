"""A set-membership slip estimator: an interval per wheel guaranteed to contain the true slip.

Assumptions (all bounds, no distributions), per sample ``k`` of length ``T_m`` [s]:

- the encoders' rim speeds are off by at most ``eps_w`` [m/s]: ``|w_hat - w| <= eps_w``
  (one count per sample, :meth:`~slipbench.closedloop.sensors.Encoders.speed_error_bound`);
- the gyro's value by at most ``eps_g`` [rad/s] (its bias bound plus its noise bound);
- the speed source's by at most ``eps_v`` [m/s];
- each slip changes by at most ``rho T_m`` from one sample to the next (``rho`` [1/s]);
- each slip lies in the a-priori range ``[i_lo, i_hi]`` (default ``[-1, 1]``: braking to spin).

Under them the interval ``[lo_k, hi_k]`` of each wheel contains the true slip of sample ``k``
in every sample; its half-width ``delta(k) = (hi_k - lo_k) / 2`` is the bound on
``|i - i_hat|`` the robust design's certificate assumes, with ``i_hat`` the midpoint.

The step works on the wheels' *ground* speeds ``a = (1 - i) w`` [m/s], in which the gyro and the
speed source are two orthogonal strips (model (3)):

    a_r - a_l in D = b [omega_hat - eps_g, omega_hat + eps_g]
    a_r + a_l in S = 2 [v_hat - eps_v, v_hat + eps_v]

1. *predict*: ``[lo, hi] <- [lo - rho T_m, hi + rho T_m]`` intersected with ``[i_lo, i_hi]``;
2. *contract* with the measurements of sample ``k`` (interval arithmetic, which is exact on
   intervals and therefore keeps the truth inside):
   ``W = [w_hat - eps_w, w_hat + eps_w]``, ``A = (1 - [lo, hi]) W``; with both strips
   ``A_r <- A_r & (S + D) / 2`` and ``A_l <- A_l & (S - D) / 2`` (the bounding box of their
   crossing, a square turned by 45 degrees; propagating the strips one at a time would stall
   there, where the two lines cross); then ``sweeps`` times
   ``A_r <- A_r & (A_l + D)``, ``A_l <- A_l & (A_r - D)`` (gyro),
   ``A_r <- A_r & (S - A_l)``, ``A_l <- A_l & (S - A_r)`` (speed); and back,
   ``[lo, hi] <- [lo, hi] & (1 - A / W)`` for each wheel whose ``W`` excludes 0 (a wheel whose
   speed may be zero learns nothing: its slip is undefined there);
3. *late speed* (latency ``L > 0``): the speed of sample ``k - L`` constrains the slip of that
   sample, within ``d = rho L T_m`` of today's: step 2 on ``[lo - d, hi + d]`` with the
   encoders and gyro of sample ``k - L`` (:mod:`.history`) and the speed gives ``[lo', hi']``,
   and ``[lo, hi] <- [lo, hi] & [lo' - d, hi' + d]``.

Every bound is widened by ``margin`` (1e-12) against rounding.  Where slip is unobservable
(:func:`~slipbench.closedloop.sensors.slip_rank` of the sample's measurements below 2:
standing still, a wheel at zero speed, no speed value on a straight line...) the contraction
cannot pin both slips; the interval then grows by up to ``rho T_m`` a sample, up to the a-priori
range, and ``IntervalState.unobservable`` says so.  Should the measurements contradict the
interval (an assumption broken), the predicted interval is kept and
``IntervalState.inconsistent`` says so: the guarantee is void for that run from then on.

Noise-free sensors (``eps = 0``) and two turning wheels pin the slip in one sample: the
interval shrinks to the true slip (to the margin).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.engine.estimating import interval_contract
from slipbench.closedloop.estimators import history
from slipbench.closedloop.estimators.history import History
from slipbench.closedloop.sensors import Measurements, Sensors, slip_rank

__all__ = ["IntervalParams", "IntervalState", "initial_state", "step"]


@dataclass(frozen=True)
class IntervalParams:
    """The error bounds the interval is guaranteed under.

    Attributes
    ----------
    wheel_base : float
        b [m].
    sample_time : float
        T_m [s].
    encoder_error : float
        eps_w [m/s], the largest error of a measured rim speed.
    gyro_error : float
        eps_g [rad/s], the largest error of a gyro value (bias and noise).
    speed_error : float
        eps_v [m/s], the largest error of a speed value.
    slip_rate : float
        rho [1/s], the largest rate of change of each slip.
    slip_range : (float, float)
        ``[i_lo, i_hi]`` [-], the a-priori range of each slip (the interval before any
        measurement, and its widest).
    latency : int
        L [samples] of the speed source.
    sweeps : int
        Passes of the gyro and speed contractions per sample.
    margin : float
        Outward widening of every bound [-], against rounding.
    """

    wheel_base: float
    sample_time: float
    encoder_error: float
    gyro_error: float
    speed_error: float
    slip_rate: float
    slip_range: tuple[float, float] = (-1.0, 1.0)
    latency: int = 0
    sweeps: int = 2
    margin: float = 1e-12

    def __post_init__(self) -> None:
        for name in ("encoder_error", "gyro_error", "speed_error", "slip_rate"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                msg = (
                    f"IntervalParams.{name}: expected a finite bound >= 0 (the interval's "
                    f"guarantee needs bounded errors), found {value}"
                )
                raise ValueError(msg)
        lo, hi = self.slip_range
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            msg = f"IntervalParams.slip_range: expected finite lo < hi, found {self.slip_range}"
            raise ValueError(msg)

    @classmethod
    def from_sensors(
        cls, sensors: Sensors, wheel_base: float, slip_rate: float, **options
    ) -> IntervalParams:
        """The bounds of ``sensors``: one count per sample for the encoders, the gyro's
        ``|bias| + noise bound``, the speed source's noise bound, its latency (a sensor with
        unbounded noise is refused by the constructor)."""
        T = sensors.sample_time
        return cls(
            wheel_base=float(wheel_base),
            sample_time=T,
            encoder_error=sensors.encoders.speed_error_bound(T),
            gyro_error=sensors.gyro.error_bound,
            speed_error=sensors.speed_source.error_bound,
            slip_rate=float(slip_rate),
            latency=sensors.speed_source.latency,
            **options,
        )


@dataclass(frozen=True)
class IntervalState:
    """The intervals, their flags and the memory (arrays only, fixed size).

    Attributes
    ----------
    lo, hi : (runs, 2) arrays
        The interval of each wheel's slip [-].
    unobservable : (runs,) bool array
        The last sample's measurements could not pin both slips (rank < 2): the interval grew.
    inconsistent : (runs,) bool array
        The measurements contradicted the interval at some sample so far (an assumption was
        broken; the guarantee is void).
    history : History
        The last L + 1 samples' encoder speeds and gyro values (for the late speed).
    """

    lo: NDArray
    hi: NDArray
    unobservable: NDArray
    inconsistent: NDArray
    history: History


def initial_state(params: IntervalParams, runs: int) -> IntervalState:
    """The a-priori range for every run, nothing observed yet."""
    lo, hi = (np.full((runs, 2), float(v)) for v in params.slip_range)
    unobservable, inconsistent = np.ones(runs, dtype=bool), np.zeros(runs, dtype=bool)
    return IntervalState(lo, hi, unobservable, inconsistent, history.empty(runs, params.latency))


def _contract(
    p: IntervalParams,
    lo: NDArray,
    hi: NDArray,
    w_hat: NDArray,
    gyro: NDArray,
    gyro_ok: bool,
    speed: NDArray,
    speed_ok: NDArray,
) -> tuple[NDArray, NDArray]:
    """Step 2 of the module docstring: the slip interval after the strips of one sample, the
    arithmetic of :func:`~slipbench.closedloop.engine.estimating.interval_contract` (one
    source with the compiled kernel) on the runs' columns."""
    lo0, lo1, hi0, hi1 = interval_contract(
        p.wheel_base, p.encoder_error, p.gyro_error, p.speed_error, p.margin, p.sweeps,
        lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1], w_hat[:, 0], w_hat[:, 1],
        gyro, gyro_ok, speed, speed_ok,
    )  # fmt: skip
    return np.stack([lo0, lo1], axis=-1), np.stack([hi0, hi1], axis=-1)


def _unless_empty(lo, hi, new_lo, new_hi):
    """``(new_lo, new_hi)`` where that interval is not empty, else ``(lo, hi)``; and where it
    was empty, (runs,) bool."""
    bad = (new_lo > new_hi).any(axis=-1)
    return np.where(bad[:, None], lo, new_lo), np.where(bad[:, None], hi, new_hi), bad


def step(
    params: IntervalParams, state: IntervalState, m: Measurements
) -> tuple[IntervalState, NDArray, NDArray]:
    """One sample: ``(state, estimate (runs, 2), half_width (runs, 2))`` (module docstring).

    The estimate is the midpoint of the interval of sample ``m.sample``'s slip [-], the
    half-width ``delta(k)`` [-].
    """
    p = params
    i_lo, i_hi = p.slip_range
    grow = p.slip_rate * p.sample_time
    lo = np.maximum(state.lo - grow, i_lo)
    hi = np.minimum(state.hi + grow, i_hi)
    hist = history.push(state.history, m)
    late = p.latency > 0
    speed_now = m.speed_valid & (not late) & (m.speed_samples > 0)
    new_lo, new_hi = _contract(
        p, lo, hi, m.encoder_speed, m.gyro, m.gyro_samples > 0, m.speed, speed_now
    )
    lo, hi, bad = _unless_empty(lo, hi, new_lo, new_hi)
    w_then = m.encoder_speed
    speed_then = m.speed_valid & late & (m.speed_samples > 0)
    if speed_then.any():
        w_then, gyro_then, count_then = history.delayed(hist, m.sample, p.latency)
        d = grow * p.latency  # |i(k) - i(k - L)| <= d
        then_lo, then_hi = np.maximum(lo - d, i_lo), np.minimum(hi + d, i_hi)
        t_lo, t_hi = _contract(
            p, then_lo, then_hi, w_then, gyro_then, count_then > 0, m.speed, speed_then
        )
        new_lo = np.where(speed_then[:, None], np.maximum(lo, t_lo - d), lo)
        new_hi = np.where(speed_then[:, None], np.minimum(hi, t_hi + d), hi)
        lo, hi, bad_then = _unless_empty(lo, hi, new_lo, new_hi)
        bad = bad | bad_then
    # the rank of this sample's rows: the gyro with today's w, the speed with its sample's w
    rims = np.stack([m.encoder_speed, w_then], axis=1)  # (runs, 2, 2)
    gyro_rows = np.stack([np.full(bad.shape, m.gyro_samples > 0), np.zeros_like(bad)], axis=1)
    speed_rows = np.stack([np.zeros_like(bad), speed_now | speed_then], axis=1)
    rank, _ = slip_rank(rims, gyro_rows, speed_rows, tol=p.encoder_error + p.margin)
    new = IntervalState(lo, hi, rank < 2, state.inconsistent | bad, hist)
    return new, 0.5 * (lo + hi), 0.5 * (hi - lo)
