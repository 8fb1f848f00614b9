"""Raw sensor samples of a simulated run, as a robot would record them: the measurements the
simulated sensors made (:func:`~slipbench.closedloop.sensors.sense` replayed on the run's
traces, with the run's own sensor noise), each at the stamps of the sensor's own samples."""

from __future__ import annotations

import math

import numpy as np

from slipbench.closedloop import sensors as sn
from slipbench.closedloop.estimators import sensing
from slipbench.closedloop.estimators.replay import SensorSamples


def simulated_measurements(sc, tr, run: int, seed: int) -> list[sn.Measurements]:
    """The measurements of run ``run`` of ``tr`` (a simulation of ``sc`` with ``seed``, on the
    kinematic plant without motor lag: its rim speeds are the applied wheel speeds)."""
    sensors, scale = sc.sensors, sc.plant.wheel_scale()
    b = sc.plant.wheel_base(sc.wheel_base)
    state = sn.initial_state(sensors, 1)
    out = []
    for k in range(tr.steps):
        truth = sensing.kinematic_motion(tr.wheels[k, run][None], tr.slip[k, run][None], b, scale)
        state, m = sn.sense(sensors, state, k, *truth, sn.sensor_noise(seed, k, 1, run))
        out.append(m)
    return out


def _source_times(k: int, rate: float, sample_time: float) -> np.ndarray:
    """The stamps [ns] of a sensor's samples (at ``j / rate``) in control sample ``k``."""
    count = sn.samples_in(k, rate, sample_time)
    first = math.ceil(k * sample_time * rate * (1.0 - 1e-9) - 1e-9)
    return np.rint(np.arange(first, first + count) / rate * 1e9).astype(np.int64)


def recorded(ms: list[sn.Measurements], sensors: sn.Sensors) -> SensorSamples:
    """``ms`` as a recording: a wheel speed per control sample (stamped mid-sample), each gyro
    sample and each speed sample at its own stamp, with the value the sensor delivered for its
    control sample (a speed L samples late stamped at the sample it describes; a dropped
    speed not recorded)."""
    T = sensors.sample_time
    L = sensors.speed_source.latency
    wheel_t = np.rint((np.arange(len(ms)) + 0.5) * T * 1e9).astype(np.int64)
    wheel = np.array([m.encoder_speed[0] for m in ms])
    gyro_t, gyro, speed_t, speed = [], [], [], []
    for m in ms:
        if m.gyro_samples:
            stamps = _source_times(m.sample, sensors.gyro.rate, T)
            assert stamps.size == m.gyro_samples
            gyro_t.append(stamps)
            gyro.append(np.full(stamps.size, m.gyro[0]))
        if m.speed_valid[0]:
            stamps = _source_times(m.sample - L, sensors.speed_source.rate, T)
            assert stamps.size == m.speed_samples
            speed_t.append(stamps)
            speed.append(np.full(stamps.size, m.speed[0]))
    return SensorSamples(
        wheel_t,
        wheel,
        np.concatenate(gyro_t),
        np.concatenate(gyro),
        np.concatenate(speed_t),
        np.concatenate(speed),
    )
