"""The set-membership estimator: its interval contains the true slip in every sample under
bounded sensor errors, shrinks to it on noise-free sensors, and grows, flagged, where slip is
unobservable."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slipbench.closedloop.estimators import interval
from slipbench.closedloop.sensors import kinematic_truth

from ..drive import B, Drive, T, drive, measure, run, sensors

RHO = 0.5  # the drive's largest slip rate [1/s]: at most 0.05 a sample


def _bounds(states):
    return np.array([s.lo for s in states]), np.array([s.hi for s in states])


def _contains(states, truth):
    lo, hi = _bounds(states)
    return (lo <= truth.slip) & (truth.slip <= hi)


def test_noise_free_sensors_pin_the_true_slip_in_one_sample():
    truth = drive(500, 40, seed=1)
    s = sensors(counts=2**40, gyro_std=0.0, speed_std=0.0)
    params = interval.IntervalParams.from_sensors(s, B, slip_rate=RHO)
    states, est, half = run(interval, params, measure(s, truth), 500)
    assert _contains(states, truth).all()
    assert half.max() < 1e-10  # from the a-priori half-width 1 to the encoders' rounding
    assert_allclose(est, truth.slip, rtol=0, atol=1e-10)
    assert not any(st.unobservable.any() or st.inconsistent.any() for st in states)


#: Sensors with bounded errors: 512-count encoders, a biased gyro at 100 Hz, a speed source
#: at 5 Hz, two samples late, that drops a fifth of its measurements.
BOUNDED = {
    "counts": 512,
    "gyro_std": 0.004,
    "gyro_bound": 0.006,
    "bias": 0.002,
    "speed_std": 0.03,
    "speed_bound": 0.05,
    "rate": (100.0, 5.0),
    "latency": 2,
    "dropout": 0.2,
}


def test_bounded_noise_the_interval_holds_the_truth_in_every_sample_of_10000_runs():
    runs, steps, rho = 10_000, 50, 0.1
    truth = drive(runs, steps, seed=2, slip_rate=rho)
    s = sensors(**BOUNDED)
    params = interval.IntervalParams.from_sensors(s, B, slip_rate=rho)
    assert params.gyro_error == pytest.approx(0.008)  # |bias| + the noise bound
    states, _, half = run(interval, params, measure(s, truth, seed=3), runs)
    assert _contains(states, truth).all()
    assert not states[-1].inconsistent.any()
    # and it is informative, far inside the a-priori range [-1, 1] after the first samples
    # (measured: median 0.084, 99 % below 0.18; the speed arrives every other sample, two
    # samples late, and a fifth of it is lost)
    assert np.median(half[10:]) < 0.1
    assert np.quantile(half[10:], 0.99) < 0.2


def test_an_understated_error_bound_breaks_the_guarantee():
    runs, steps = 2000, 60
    truth = drive(runs, steps, seed=2, slip_rate=RHO)
    s = sensors(**BOUNDED)
    right = interval.IntervalParams.from_sensors(s, B, slip_rate=RHO)
    wrong = dataclasses.replace(right, gyro_error=0.0, speed_error=0.0)  # bias and noise ignored
    states, _, _ = run(interval, wrong, measure(s, truth, seed=3), runs)
    broken = ~_contains(states, truth).all(axis=(0, 2)) | states[-1].inconsistent
    assert broken.mean() > 0.5  # the containment test above can fail


def test_standing_still_widens_the_interval_by_the_slip_rate_and_says_so():
    truth = drive(200, 60, seed=4, slip_rate=0.0)  # the slip is constant: rho = 0 would hold
    rim = truth.rim.copy()
    rim[20:40] = 0.0  # samples 20-39: the robot stands
    v, omega = kinematic_truth(rim, truth.slip, B)
    still = Drive(rim, truth.slip, v, omega)
    s = sensors(**BOUNDED)
    params = interval.IntervalParams.from_sensors(s, B, slip_rate=RHO)
    ms = measure(s, still, seed=5)
    states, _, half = run(interval, params, ms, 200)
    assert _contains(states, still).all()
    flags = np.array([st.unobservable for st in states])  # (N, runs)
    assert flags[21:40].all()  # the late speed of sample 19 still reaches sample 21
    # moving, a sample is unobservable by itself where no speed value arrives (5 Hz, dropouts)
    speed = np.array([m.speed_valid for m in ms])
    assert (flags[45:] == ~speed[45:]).all()
    # each standing sample moves each bound out by rho T (until the a-priori range [-1, 1])
    lo, hi = _bounds(states)
    assert_allclose(lo[23:40], np.maximum(lo[22:39] - RHO * T, -1.0), rtol=0, atol=1e-12)
    assert_allclose(hi[23:40], np.minimum(hi[22:39] + RHO * T, 1.0), rtol=0, atol=1e-12)
    assert (half[39] > half[19] + 0.4).all()
    assert (half[55] < half[39]).all()  # and it shrinks once the wheels turn again


def test_no_speed_source_on_a_straight_line_leaves_the_common_slip_unobservable():
    d = drive(300, 80, seed=6, slip_rate=RHO)
    rim = np.repeat(d.rim[..., :1], 2, axis=-1)  # equal wheel speeds
    truth = Drive(rim, d.slip, *kinematic_truth(rim, d.slip, B))
    s = sensors(**{**BOUNDED, "dropout": 1.0})
    params = interval.IntervalParams.from_sensors(s, B, slip_rate=RHO)
    states, _, half = run(interval, params, measure(s, truth, seed=7), 300)
    assert _contains(states, truth).all()
    assert all(st.unobservable.all() for st in states)
    # the gyro keeps the two slips together; their common value drifts to the a-priori range
    lo, _ = _bounds(states)
    assert np.median(half[-1]) > 0.5
    spread = np.abs(lo[-1, :, 0] - lo[-1, :, 1])
    assert np.median(spread) < 0.2


def test_the_interval_never_leaves_the_a_priori_range():
    truth = drive(100, 30, seed=8, slip_rate=RHO)
    s = sensors(**{**BOUNDED, "dropout": 1.0})
    params = interval.IntervalParams.from_sensors(s, B, slip_rate=RHO, slip_range=(0.0, 0.5))
    states, est, half = run(interval, params, measure(s, truth, seed=9), 100)
    lo, hi = _bounds(states)
    assert lo.min() >= 0.0
    assert hi.max() <= 0.5
    assert_allclose(est, 0.5 * (lo + hi), rtol=0, atol=1e-15)
    assert_allclose(half, 0.5 * (hi - lo), rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"gyro_error": math.inf}, "IntervalParams.gyro_error: expected a finite bound"),
        ({"slip_rate": -1.0}, "IntervalParams.slip_rate"),
        ({"slip_range": (0.3, 0.1)}, "IntervalParams.slip_range"),
    ],
)
def test_bad_interval_parameters_are_refused(change, needle):
    base = {
        "wheel_base": B,
        "sample_time": T,
        "encoder_error": 0.01,
        "gyro_error": 0.01,
        "speed_error": 0.01,
        "slip_rate": RHO,
    }
    with pytest.raises(ValueError, match=needle):
        interval.IntervalParams(**{**base, **change})


def test_sensors_with_unbounded_noise_give_no_interval():
    with pytest.raises(ValueError, match="gyro_error: expected a finite bound"):
        interval.IntervalParams.from_sensors(sensors(), B, slip_rate=RHO)
