"""The extended Kalman filter on slip: exact on noise-free sensors, and consistent (its
normalised estimation error squared within the chi-square band) on noisy ones."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import stats

from slipbench.closedloop.engine.noise import normals
from slipbench.closedloop.estimators import ekf
from slipbench.closedloop.sensors import kinematic_truth

from ..drive import B, Drive, T, drive, measure, run, sensors

Q = 0.05  # the slips' random-walk density [1/sqrt(s)]
RUNS, STEPS = 500, 100
#: The band of the run-averaged NEES at each sample: two-sided 99 % of chi^2(2 RUNS) / RUNS.
BAND = stats.chi2.ppf([0.005, 0.995], 2 * RUNS) / RUNS  # [1.78, 2.24]


def test_noise_free_sensors_give_the_true_slip():
    truth = drive(200, 40, seed=1)
    s = sensors(counts=2**40, gyro_std=0.0, speed_std=0.0)
    params = ekf.EkfParams.from_sensors(s, B, slip_rate_std=Q)
    _, est, half = run(ekf, params, measure(s, truth), 200)
    # both measurements pin both slips in the first sample: to the encoders' 1e-11 m/s
    assert_allclose(est, truth.slip, rtol=0, atol=1e-9)
    assert half[0].max() < 1e-6 < 3 * params.initial_std  # and the filter knows it
    # the prior is off by up to 0.35: the first sample moved it
    assert np.abs(truth.slip[0] - params.initial_slip).max() > 0.1


def _gaussian_walk(runs, steps, params, seed):
    """Slips as the filter models them: the prior, then a random walk of density Q."""
    z = normals(seed, runs, steps, channels=2)
    slip = np.empty((steps, runs, 2))
    slip[0] = np.asarray(params.initial_slip) + params.initial_std * z[0]
    for k in range(1, steps):
        slip[k] = slip[k - 1] + Q * math.sqrt(T) * z[k]
    return slip


def _nees(params, s, seed=0):
    wheels = drive(RUNS, STEPS, seed=seed + 1)
    slip = _gaussian_walk(RUNS, STEPS, params, seed + 2)
    v, omega = kinematic_truth(wheels.rim, slip, B)
    truth = Drive(wheels.rim, slip, v, omega)
    states, est, _ = run(ekf, params, measure(s, truth, seed=seed + 3), RUNS)
    err = truth.slip - est  # (N, runs, 2)
    P = np.array([st.cov for st in states])
    return np.einsum("nri,nrij,nrj->nr", err, np.linalg.inv(P), err).mean(axis=1)


def test_the_filters_nees_lies_in_its_chi_square_band():
    s = sensors(counts=2**30, gyro_std=0.01, speed_std=0.02, bias=0.004)
    params = ekf.EkfParams.from_sensors(s, B, slip_rate_std=Q, initial_slip=(0.2, 0.2))
    assert params.gyro_bias == 0.004
    nees = _nees(params, s)
    inside = (nees > BAND[0]) & (nees < BAND[1])
    # 99 % expected at each of the 100 samples; 95 % is 4 sigma of the binomial below it
    assert inside.mean() >= 0.95, (nees.min(), nees.max())
    assert_allclose(nees.mean(), 2.0, rtol=0.03)


@pytest.mark.parametrize(
    ("change", "side"),
    [
        ({"gyro_std": 0.005, "speed_std": 0.01}, "above"),
        ({"gyro_std": 0.02, "speed_std": 0.04}, "below"),
    ],
)
def test_a_mistuned_filter_leaves_the_band(change, side):
    s = sensors(counts=2**30, gyro_std=0.01, speed_std=0.02)
    right = ekf.EkfParams.from_sensors(s, B, slip_rate_std=Q, initial_slip=(0.2, 0.2))
    nees = _nees(dataclasses.replace(right, **change), s)
    out = nees > BAND[1] if side == "above" else nees < BAND[0]
    assert out[10:].mean() > 0.9  # the band test above can fail


def _straight(runs, steps, seed):
    """A drive on a straight line: both rim speeds the right one's."""
    d = drive(runs, steps, seed=seed)
    rim = np.repeat(d.rim[..., :1], 2, axis=-1)
    return Drive(rim, d.slip, *kinematic_truth(rim, d.slip, B))


def test_without_a_speed_source_on_a_straight_line_the_filter_says_it_is_lost():
    truth = _straight(300, 60, seed=4)
    s = sensors(counts=2**30, gyro_std=0.002, speed_std=0.02, dropout=1.0)
    params = ekf.EkfParams.from_sensors(s, B, slip_rate_std=Q)
    _, _, half = run(ekf, params, measure(s, truth), 300)
    with_speed = sensors(counts=2**30, gyro_std=0.002, speed_std=0.02)
    _, _, half_speed = run(ekf, params, measure(with_speed, truth), 300)
    assert np.median(half[-1]) > 3 * np.median(half_speed[-1])
    # the common slip walks unseen: its variance grows by the walk's every sample
    assert (np.diff(half[5:], axis=0) > 0).all()
