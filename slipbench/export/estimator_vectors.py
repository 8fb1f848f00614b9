"""Test vectors of an exported estimator: one run of realistic sensor measurements and what the
numpy estimator (:mod:`slipbench.closedloop.estimators`) makes of them, sample by sample.

The run (:func:`drive`, :data:`PHASES`) visits every case the estimators distinguish: standing
still (nothing observable), curves with a speed source that drops a fifth of its values or
more, a change of both slips, a straight stretch without any speed value (GNSS in a tunnel:
the common slip is unobservable), a pivot on the left wheel (its slip is undefined) and curves
again.  The sensors are the estimator's own (:func:`slipbench.closedloop.sensors.sense`, the
counter-based noise of seed :data:`VECTOR_SEED`), with their dropout raised to
:data:`MIN_DROPOUT` so that every run has dropouts.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop import sensors as sn
from slipbench.closedloop.estimators import ekf, interval
from slipbench.export.estimatordata import EstimatorData

__all__ = [
    "FLAG_INCONSISTENT",
    "FLAG_NONFINITE",
    "FLAG_UNOBSERVABLE",
    "MIN_DROPOUT",
    "PHASES",
    "VECTOR_SEED",
    "EstimatorVectors",
    "drive",
    "make_estimator_vectors",
]

#: The flags an exported step returns (bitmask): the interval's ``unobservable`` and
#: ``inconsistent`` (:class:`~slipbench.closedloop.estimators.interval.IntervalState`), and a
#: non-finite input (the C step's own: it then leaves its state alone).
FLAG_UNOBSERVABLE, FLAG_INCONSISTENT, FLAG_NONFINITE = 1, 2, 4

VECTOR_SEED = 2_026_033
MIN_DROPOUT = 0.2

#: The run's phases: (name, samples).
PHASES = (
    ("standstill", 30),
    ("curves", 100),
    ("slip change", 50),
    ("straight, no speed source", 80),
    ("pivot on the left wheel", 30),
    ("curves again", 110),
)


@dataclass(frozen=True)
class EstimatorVectors:
    """The vectors of one run, sample by sample (n samples).

    Attributes
    ----------
    inputs : (n, 4) array
        ``encoder_speed`` r, l [m/s], ``gyro`` [rad/s], ``speed`` [m/s]
        (:class:`~slipbench.closedloop.sensors.Measurements`).
    counts : (n, 3) int array
        ``gyro_samples``, ``speed_valid`` (0 or 1), ``speed_samples``.
    estimate, half_width : (n, 2) arrays
        The numpy estimator's output [-].
    flags : (n,) int array
        :data:`FLAG_UNOBSERVABLE` | :data:`FLAG_INCONSISTENT` (the ekf: 0).
    slip : (n, 2) array
        The true slip [-] (for the record: the C test does not need it).
    """

    inputs: NDArray
    counts: NDArray
    estimate: NDArray
    half_width: NDArray
    flags: NDArray
    slip: NDArray


def drive(
    v_ref_bounds: tuple[float, float], slip_bounds: tuple[float, float]
) -> tuple[NDArray, NDArray, NDArray]:
    """The run's true rim speeds (n, 1, 2) [m/s], slips (n, 1, 2) [-] and whether its speed
    source is out (n,), for the phases of :data:`PHASES`, with wheel speeds inside the law's
    reference range (its upper part) and slips inside its slip range."""
    v_lo, v_hi = (float(v) for v in v_ref_bounds)
    s_lo, s_hi = (float(s) for s in slip_bounds)
    centre, amp = v_lo + 0.6 * (v_hi - v_lo), 0.25 * (v_hi - v_lo)
    slip_a = np.array([s_lo + 0.3 * (s_hi - s_lo), s_lo + 0.5 * (s_hi - s_lo)])
    slip_b = np.array([s_lo + 0.7 * (s_hi - s_lo), s_lo + 0.4 * (s_hi - s_lo)])
    rims, slips, out = [], [], []
    for name, n in PHASES:
        k = np.arange(n)[:, None]
        curve = centre + amp * np.sin(2 * np.pi * k / 40.0 + np.array([0.0, 0.5 * np.pi]))
        ramp = np.minimum(1.0, (k + 1) / 10.0)
        slip = np.broadcast_to(slip_a, (n, 2))
        if name == "standstill":
            rim = np.zeros((n, 2))
        elif name == "curves":
            rim = ramp * curve
        elif name == "slip change":
            rim = curve
            slip = slip_a + (slip_b - slip_a) * np.minimum(1.0, k / (n - 10.0))
        elif name == "straight, no speed source":
            rim = np.full((n, 2), centre)
            slip = np.broadcast_to(slip_b, (n, 2))
        elif name == "pivot on the left wheel":
            rim = np.stack([np.full(n, centre), np.zeros(n)], axis=-1)
            slip = np.broadcast_to(slip_b, (n, 2))
        else:
            rim = curve
            slip = slip_b + (slip_a - slip_b) * np.minimum(1.0, k / (n - 10.0))
        rims.append(rim)
        slips.append(slip)
        out.append(np.full(n, name == "straight, no speed source"))
    return np.concatenate(rims)[:, None], np.concatenate(slips)[:, None], np.concatenate(out)


def make_estimator_vectors(
    estimator: EstimatorData,
    v_ref_bounds: tuple[float, float],
    slip_bounds: tuple[float, float],
    seed: int = VECTOR_SEED,
) -> EstimatorVectors:
    """The run of :func:`drive` measured by ``estimator.sensors`` and estimated by the numpy
    ``step`` of ``estimator.params``, one run (batch axis of length 1)."""
    params, sensors = estimator.params, estimator.sensors
    module = ekf if estimator.name == "ekf" else interval
    src = sensors.speed_source
    dropped = dataclasses.replace(src, dropout=max(src.dropout, MIN_DROPOUT))
    normal = dataclasses.replace(sensors, speed_source=dropped)
    tunnel = dataclasses.replace(sensors, speed_source=dataclasses.replace(src, dropout=1.0))
    rim, slip, out = drive(v_ref_bounds, slip_bounds)
    v, omega = sn.kinematic_truth(rim, slip, params.wheel_base)

    sense_state = sn.initial_state(sensors, 1)
    state = module.initial_state(params, 1)
    rows = []
    for k in range(len(rim)):
        noise = sn.sensor_noise(seed, k, 1)
        which = tunnel if out[k] else normal
        sense_state, m = sn.sense(which, sense_state, k, rim[k], v[k], omega[k], noise)
        state, est, half = module.step(params, state, m)
        flags = 0
        if estimator.name == "interval":
            flags = FLAG_UNOBSERVABLE * int(state.unobservable[0])
            flags |= FLAG_INCONSISTENT * int(state.inconsistent[0])
        rows.append(
            (
                [m.encoder_speed[0, 0], m.encoder_speed[0, 1], m.gyro[0], m.speed[0]],
                [m.gyro_samples, int(m.speed_valid[0]), m.speed_samples],
                est[0],
                half[0],
                flags,
            )
        )
    inputs, counts, est, half, flags = (np.array(col) for col in zip(*rows, strict=True))
    return EstimatorVectors(inputs, counts.astype(np.int64), est, half, flags, slip[:, 0])
