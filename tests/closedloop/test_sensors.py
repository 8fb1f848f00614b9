"""The sensor models: encoder quantisation, the gyro's rate, bias and noise, the speed source's
rate, latency and counter-based dropouts, and the rank of slip from them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from slipbench.closedloop import sensors as sn

from .drive import B, T, drive, measure, sensors


def _stack(ms, name):
    return np.array([getattr(m, name) for m in ms])


# ------------------------------------------------------------------------------ encoders


def test_encoder_speeds_are_count_differences_off_by_less_than_one_count():
    truth = drive(300, 60, seed=3)
    s = sensors(counts=512)
    ms = measure(s, truth)
    w_hat = _stack(ms, "encoder_speed")
    count = s.encoders.resolution * s.encoders.wheel_radius / T  # one count a sample [m/s]
    assert_allclose(count, s.encoders.speed_error_bound(T), rtol=1e-15)
    assert_allclose(count, 2 * math.pi * 0.1 / (512 * T), rtol=1e-15)
    counts = w_hat / count
    assert_allclose(counts, np.round(counts), rtol=0, atol=1e-9)  # whole counts
    error = np.abs(w_hat - truth.rim)
    assert error.max() < count
    assert error.max() > 0.9 * count  # the bound is tight, not a loose one


def test_fine_encoders_measure_the_rim_speed():
    truth = drive(50, 40, seed=4)
    ms = measure(sensors(counts=2**40), truth)
    assert_allclose(_stack(ms, "encoder_speed"), truth.rim, rtol=0, atol=1e-9)


def test_the_encoder_angle_starts_where_it_is_told():
    s = sensors(counts=4)  # a count every quarter turn
    state = sn.initial_state(s, 2, angle=np.array([[0.0, 0.0], [1.5, 1.5]]))
    assert_array_equal(state.counts, [[0, 0], [0, 0]])
    rim = np.full((2, 2), 0.1 * 0.2 / T)  # 0.2 rad in the sample
    noise = sn.sensor_noise(0, 0, 2)
    _, m = sn.sense(s, state, 0, rim, np.zeros(2), np.zeros(2), noise)
    step = 2 * math.pi / 4 * 0.1 / T
    assert_allclose(m.encoder_speed, [[0.0, 0.0], [step, step]], rtol=1e-15)  # 1.7 rad: 1 count


# ------------------------------------------------------------------------------ gyro


def test_samples_in_a_control_sample():
    assert [sn.samples_in(k, 10.0, T) for k in range(5)] == [1] * 5
    assert [sn.samples_in(k, 100.0, T) for k in range(5)] == [10] * 5
    # 3 Hz: samples at 0, 1/3, 2/3, 1 s fall in the samples 0, 3, 6 and 10
    assert [sn.samples_in(k, 3.0, T) for k in range(11)] == [1, 0, 0, 1, 0, 0, 1, 0, 0, 0, 1]
    assert sum(sn.samples_in(k, 7.0, T) for k in range(1000)) == 700


def test_a_slow_gyro_holds_its_last_sample_and_says_it_is_stale():
    truth = drive(20, 11, seed=5)
    ms = measure(sensors(gyro_std=0.0, rate=(3.0, 10.0)), truth)
    fresh = [m.gyro_samples for m in ms]
    assert fresh == [1, 0, 0, 1, 0, 0, 1, 0, 0, 0, 1]
    gyro = _stack(ms, "gyro")
    for k, taken in ((1, 0), (2, 0), (4, 3), (9, 6)):
        assert_array_equal(gyro[k], gyro[taken])
        assert not ms[k].gyro_valid.any()
    for k in (0, 3, 6, 10):
        assert_allclose(gyro[k], truth.omega[k], rtol=0, atol=1e-15)
        assert ms[k].gyro_valid.all()


def test_gyro_bias_and_the_noise_of_a_mean_of_samples():
    runs, sigma, bias = 20_000, 0.01, 0.003
    truth = drive(runs, 1, seed=6)
    ms = measure(sensors(gyro_std=sigma, bias=bias, rate=(100.0, 10.0)), truth, seed=7)
    error = ms[0].gyro - truth.omega[0]
    assert ms[0].gyro_samples == 10
    se = sigma / math.sqrt(10)  # the mean of 10 samples
    assert abs(error.mean() - bias) < 5 * se / math.sqrt(runs)
    # the sample std of 20 000 normals is within 3 % of the truth at far more than 5 sigma
    assert_allclose(error.std(), se, rtol=0.03)


def test_bounded_noise_stays_within_the_bound():
    truth = drive(2000, 5, seed=8)
    s = sensors(gyro_std=0.01, gyro_bound=0.005, bias=-0.002, speed_std=0.05, speed_bound=0.02)
    ms = measure(s, truth)
    g_err = _stack(ms, "gyro") - truth.omega
    v_err = _stack(ms, "speed") - truth.v
    assert np.abs(g_err).max() <= s.gyro.error_bound + 1e-15
    assert np.abs(v_err).max() <= s.speed_source.error_bound + 1e-15
    assert s.gyro.error_bound == pytest.approx(0.007)
    # the clip acts: N(0, 0.01/sqrt(10)) exceeds 0.005 in 11 % of the draws
    assert (np.abs(g_err + 0.002) > 0.005 - 1e-12).mean() > 0.05


# ------------------------------------------------------------------------------ speed source


def test_the_speed_of_sample_k_arrives_with_sample_k_plus_the_latency():
    truth = drive(10, 30, seed=9)
    ms = measure(sensors(speed_std=0.0, latency=3, rate=(100.0, 5.0)), truth)
    valid = _stack(ms, "speed_valid")
    speed = _stack(ms, "speed")
    assert not valid[:3].any()
    for k in range(3, 30):
        taken = (k - 3) % 2 == 0  # 5 Hz: a sample every other control sample
        assert valid[k].all() == taken
        assert not valid[k].any() or taken
        if taken:
            assert_allclose(speed[k], truth.v[k - 3], rtol=0, atol=1e-15)
        else:
            assert_array_equal(speed[k], speed[k - 1])  # held
    assert [m.speed_samples for m in ms[:6]] == [0, 0, 0, 1, 0, 1]


def test_dropouts_are_counter_based_and_have_their_probability():
    runs, p = 40_000, 0.3
    truth = drive(runs, 2, seed=10)
    s = sensors(dropout=p)
    lost = ~_stack(measure(s, truth, seed=11), "speed_valid")
    binomial = math.sqrt(p * (1 - p) / runs)
    assert abs(lost[0].mean() - p) < 5 * binomial
    assert abs(lost[1].mean() - p) < 5 * binomial
    assert 0.0 < (lost[0] & lost[1]).mean() < 2 * p * p  # independent between samples
    # a run's draws depend neither on the batch nor on its chunk
    part = drive(runs, 2, seed=10)
    part = type(part)(*(a[:, 1000:1100] for a in (part.rim, part.slip, part.v, part.omega)))
    lost_part = ~_stack(measure(s, part, seed=11, first=1000), "speed_valid")
    assert_array_equal(lost_part, lost[:, 1000:1100])
    assert not np.array_equal(~_stack(measure(s, truth, seed=12), "speed_valid"), lost)


def test_sensor_noise_is_not_the_closed_loops_noise():
    from slipbench.closedloop.simulate import run_noise

    z = run_noise(5, 8, 4)  # (steps, runs, 7)
    for k in range(4):
        noise = sn.sensor_noise(5, k, 8)
        for column in range(7):
            assert not np.allclose(noise.gyro, z[k, :, column])
            assert not np.allclose(noise.speed, z[k, :, column])
        assert ((noise.dropout >= 0) & (noise.dropout < 1)).all()


def test_a_source_that_always_drops_out_never_delivers():
    truth = drive(50, 10, seed=13)
    ms = measure(sensors(dropout=1.0), truth)
    assert not _stack(ms, "speed_valid").any()


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda: sn.Encoders(0, 0.1), "Encoders.counts_per_revolution: expected >= 1"),
        (lambda: sn.Encoders(512, -0.1), "Encoders.wheel_radius"),
        (lambda: sn.Gyro(0.0, 0.01), "Gyro.rate: expected a positive rate"),
        (lambda: sn.Gyro(100.0, math.nan), "Gyro.noise_std"),
        (lambda: sn.SpeedSource(10.0, latency=-1), "SpeedSource.latency"),
        (lambda: sn.SpeedSource(10.0, dropout=1.5), "SpeedSource.dropout"),
        (lambda: sn.SpeedSource(10.0, noise_bound=-1.0), "SpeedSource.noise_bound"),
    ],
)
def test_bad_sensor_parameters_are_refused(make, needle):
    with pytest.raises(ValueError, match=needle):
        make()


def test_unbounded_noise_has_an_infinite_error_bound_unless_it_is_zero():
    assert sn.Gyro(100.0, 0.01).error_bound == math.inf
    assert sn.Gyro(100.0, 0.0, bias=0.002).error_bound == 0.002
    assert sn.SpeedSource(10.0, noise_std=0.0).error_bound == 0.0


# ------------------------------------------------------------------------------ observability


def _one(w, gyro, speed):
    w = np.asarray(w, dtype=float).reshape(1, 1, 2)
    return sn.slip_rank(w, np.array([[gyro]]), np.array([[speed]]))


@pytest.mark.parametrize(
    ("w", "gyro", "speed", "rank"),
    [
        ((1.0, 0.8), True, True, 2),  # both wheels turn, both sensors: observable
        ((1.0, 1.0), True, True, 2),  # equal speeds are fine with a speed source
        ((0.0, 0.0), True, True, 0),  # standing still
        ((1.0, 0.0), True, True, 1),  # one wheel at zero speed: its slip is undefined
        ((0.0, 0.7), True, True, 1),
        ((1.0, 0.8), True, False, 1),  # gyro alone: the difference only
        ((1.0, 0.8), False, True, 1),  # speed alone: the sum only
        ((1.0, 0.8), False, False, 0),  # encoders alone
    ],
)
def test_slip_rank_of_one_sample(w, gyro, speed, rank):
    got, s_min = _one(w, gyro, speed)
    assert int(got[0]) == rank
    assert (s_min[0] > 1e-9) == (rank == 2)


def test_both_sensors_have_the_determinant_of_the_docstring():
    w = np.array([1.2, 0.5])
    _, s_min = _one(w, True, True)
    J = np.array([[-w[0], w[1]], [-w[0], -w[1]]]) / 2
    assert_allclose(abs(np.linalg.det(J)), w[0] * w[1] / 2, rtol=1e-14)
    assert_allclose(s_min[0], np.linalg.svd(J, compute_uv=False)[-1], rtol=1e-14)


def test_a_window_of_gyro_samples_needs_a_changing_wheel_speed_ratio():
    gyro, none = np.ones((1, 3), bool), np.zeros((1, 3), bool)
    straight = np.array([[[1.0, 1.0], [0.7, 0.7], [1.3, 1.3]]])  # equal wheel speeds
    turning = np.array([[[1.0, 1.0], [0.7, 0.9], [1.3, 1.3]]])
    assert sn.slip_rank(straight, gyro, none)[0][0] == 1  # never the common slip
    assert sn.slip_rank(turning, gyro, none)[0][0] == 2
    assert sn.slip_rank(straight, none, gyro)[0][0] == 1  # a speed source alone: the same
    assert sn.slip_rank(turning, none, gyro)[0][0] == 2


def test_slip_rank_is_batched_over_runs():
    w = np.array([[1.0, 0.8], [0.0, 0.0], [1.0, 0.0]])[:, None, :]
    on = np.ones((3, 1), bool)
    rank, s_min = sn.slip_rank(w, on, on)
    assert_array_equal(rank, [2, 0, 1])
    assert s_min.shape == (3,)


def test_kinematic_truth_is_model_3():
    w, i = np.array([[1.0, 0.6]]), np.array([[0.2, 0.1]])
    v, omega = sn.kinematic_truth(w, i, B)
    assert_allclose(v, [(0.8 * 1.0 + 0.9 * 0.6) / 2], rtol=1e-15)
    assert_allclose(omega, [(0.8 * 1.0 - 0.9 * 0.6) / B], rtol=1e-15)
