"""A batched truth for the sensor and estimator tests: wheel speeds and slips that wander per
run (counter-based draws), the motion of model (3) they make, and the sensors run over it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slipbench.closedloop import sensors as sn
from slipbench.closedloop.engine.noise import normals

B, T = 0.5, 0.1  # the paper's wheel base [m] and sample time [s]


@dataclass(frozen=True)
class Drive:
    """The true motion, time first: rim speeds and slips (N, runs, 2), v and omega (N, runs)."""

    rim: np.ndarray
    slip: np.ndarray
    v: np.ndarray
    omega: np.ndarray


def drive(runs, steps, seed=0, *, slip_rate=0.5, slip=(0.05, 0.35), speed=(0.3, 1.5), start=None):
    """Rim speeds walking by 0.05 m/s a sample inside ``speed``; slips starting in ``slip`` and
    changing by at most ``slip_rate T`` a sample (clipped into ``slip``)."""
    z = normals(seed, runs, steps, channels=6)  # (N, runs, 6)
    lo, hi = slip
    w = np.empty((steps, runs, 2))
    i = np.empty((steps, runs, 2))
    w[0] = speed[0] + (speed[1] - speed[0]) * (0.5 + 0.15 * z[0, :, 0:2])
    w[0] = np.clip(w[0], *speed)
    i[0] = np.clip(0.5 * (lo + hi) + 0.25 * (hi - lo) * z[0, :, 2:4], lo, hi)
    if start is not None:
        i[0] = start
    for k in range(1, steps):
        w[k] = np.clip(w[k - 1] + 0.05 * z[k, :, 0:2], *speed)
        i[k] = np.clip(i[k - 1] + slip_rate * T * np.clip(z[k, :, 2:4], -1, 1), lo, hi)
    v, omega = sn.kinematic_truth(w, i, B)
    return Drive(w, i, v, omega)


def measure(sensors, truth, seed=0, first=0):
    """The sensors' :class:`~slipbench.closedloop.sensors.Measurements` of every sample."""
    steps, runs = truth.v.shape
    state = sn.initial_state(sensors, runs)
    out = []
    for k in range(steps):
        noise = sn.sensor_noise(seed, k, runs, first)
        state, m = sn.sense(sensors, state, k, truth.rim[k], truth.v[k], truth.omega[k], noise)
        out.append(m)
    return out


def run(module, params, measurements, runs):
    """Every step of an estimator: the states and the estimates and half-widths (N, runs, 2)."""
    state = module.initial_state(params, runs)
    states, est, half = [], [], []
    for m in measurements:
        state, e, h = module.step(params, state, m)
        states.append(state)
        est.append(e)
        half.append(h)
    return states, np.array(est), np.array(half)


def sensors(
    counts=2048,
    gyro_std=0.002,
    gyro_bound=np.inf,
    bias=0.0,
    speed_std=0.02,
    speed_bound=np.inf,
    rate=(100.0, 10.0),
    latency=0,
    dropout=0.0,
    radius=0.1,
):
    """A sensor set at the paper's T_m."""
    return sn.Sensors(
        sn.Encoders(counts, radius),
        sn.Gyro(rate[0], gyro_std, gyro_bound, bias),
        sn.SpeedSource(rate[1], latency, speed_std, speed_bound, dropout),
        T,
    )
