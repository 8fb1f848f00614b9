"""Metrics on hand-made traces, and the Monte Carlo summary."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import stats

from slipbench.closedloop.metrics import METRICS, per_run_metrics, summarize, summarize_runs
from slipbench.closedloop.traces import MetricSpec, Traces


def make_traces(e_true, wheels, cmd=None, u=None, diverged_at=None, controller_s=0.0):
    N = wheels.shape[0]
    n = wheels.shape[1]
    cmd = wheels if cmd is None else cmd
    u = np.zeros_like(wheels) if u is None else u
    return Traces(
        t=np.arange(N + 1) * 0.1,
        pose=np.zeros((N + 1, n, 3)),
        ref_pose=np.zeros((N + 1, 3)),
        e_true=e_true,
        e_meas=e_true[:-1],
        ref_wheels=np.ones((N, 2)),
        slip=np.zeros((N, n, 2)),
        slip_est=np.zeros((N, n, 2)),
        u=u,
        cmd=cmd,
        wheels=wheels,
        slip_clipped=np.array([1] * n),
        diverged_at=np.full(n, N + 1) if diverged_at is None else np.asarray(diverged_at),
        controller_s=controller_s,
        controller="x",
        seed=0,
    )


def test_metrics_by_hand():
    e = np.array([[[0.3, 0.4, 0.0]], [[0.0, -0.4, 0.1]], [[0.0, 0.0, 0.6]]])  # (3, 1, 3)
    wheels = np.array([[[1.0, 1.0]], [[1.5, 0.5]]])  # (2, 1, 2)
    cmd = np.array([[[1.0, 3.0]], [[-0.1, 0.5]]])
    u = np.array([[[0.1, 0.0]], [[-0.1, 0.2]]])
    P = np.eye(3) * 4.0  # e'Pe <= 1 iff |e| <= 0.5
    tr = make_traces(e, wheels, cmd, u, controller_s=2e-6)
    m = per_run_metrics(tr, MetricSpec.of(P, [1.0, 1.0, 0.5], 2.5, 0.1, 5.0))
    assert set(m) == set(METRICS)
    assert_allclose(m["rms_e_x"], np.sqrt(0.09 / 3))
    assert_allclose(m["rms_e_y"], np.sqrt(0.32 / 3))
    assert_allclose(m["max_abs_e_theta"], 0.6)
    assert_allclose(m["iae_e_y"], (0.4 + 0.4) * 0.1)  # samples 0 .. N-1
    assert_allclose(m["final_error_norm"], 0.6)
    assert_allclose(m["wheel_tv"], 0.5 + 0.5)
    assert_allclose(m["virtual_tv"], 0.2 + 0.2)
    assert_allclose(m["saturation_fraction"], 2 / 4)
    assert_allclose(m["state_violation_fraction"], 1 / 3)  # |e_theta| = 0.6 > 0.5
    assert_allclose(m["ellipsoid_fraction"], 2 / 3)  # |e| = 0.5, 0.41, 0.6
    assert_allclose(m["slip_clip_fraction"], 1 / 4)
    assert_allclose(m["step_time_us"], 1.0)
    assert_allclose(m["diverged_fraction"], 0.0)


def test_diverged_runs_use_their_valid_part_and_leave_the_summaries():
    e = np.zeros((4, 2, 3))
    e[:, 0, 1] = 0.1
    e[:, 1, 1] = [0.2, 0.2, np.nan, np.nan]
    wheels = np.ones((3, 2, 2))
    wheels[2:, 1] = np.nan
    tr = make_traces(e, wheels, diverged_at=[4, 1])  # run 0 finished (N + 1), run 1 stopped
    m = per_run_metrics(tr, MetricSpec.of(np.eye(3), np.ones(3), 2.5, 0.1, 5.0))
    assert_allclose(m["rms_e_y"], [0.1, 0.2])
    s = summarize_runs(m, tr.diverged)
    assert s["rms_e_y"].runs == 1
    assert s["rms_e_y"].mean == pytest.approx(0.1)
    assert s["diverged_fraction"].runs == 2
    assert s["diverged_fraction"].mean == pytest.approx(0.5)


def test_summary_matches_scipy_t_interval():
    x = np.array([1.0, 2.0, 4.0, 7.0, 11.0])
    s = summarize(x)
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert s.mean == pytest.approx(x.mean())
    assert s.std == pytest.approx(x.std(ddof=1))
    assert (s.ci95_low, s.ci95_high) == pytest.approx((lo, hi))
    assert s.runs == 5


def test_summary_of_one_run_has_no_interval():
    s = summarize(np.array([3.0]))
    assert s.mean == 3.0
    assert np.isnan(s.std)
    assert np.isnan(s.ci95_low)
    assert s.runs == 1


def test_estimator_metrics_by_hand():
    from dataclasses import replace

    from slipbench.closedloop.metrics import ESTIMATOR_METRICS

    N, n = 4, 2
    tr = make_traces(np.zeros((N + 1, n, 3)), np.ones((N, n, 2)), diverged_at=[N + 1, 2])
    slip = np.full((N, n, 2), 0.2)
    est = slip + np.array([0.01, -0.03])  # errors 0.01 (right) and 0.03 (left)
    bound = np.array([[[0.02, 0.04]], [[0.02, 0.02]], [[0.005, 0.04]], [[np.inf, 0.04]]])
    bound = np.broadcast_to(bound, (N, n, 2)).copy()
    est[2:, 1] = bound[2:, 1] = slip[2:, 1] = np.nan  # run 1 stopped after sample 1
    tr = replace(tr, slip=slip, slip_est=est, slip_bound=bound)
    spec = MetricSpec.of(np.eye(3), np.ones(3), 2.5, 0.1, 5.0, 0.03)
    m = per_run_metrics(tr, spec)
    assert set(m) == set(METRICS) | set(ESTIMATOR_METRICS)
    # run 0: bounds (larger wheel) 0.04, 0.02, 0.04, void; within 0.03 only the second
    assert_allclose(m["slip_bound_within_tolerance_fraction"], [1 / 4, 1 / 2])
    assert_allclose(m["slip_bound_mean"], [(0.04 + 0.02 + 0.04) / 3, 0.03])
    assert_allclose(m["slip_bound_void_fraction"], [1 / 4, 0.0])
    # exceeded: sample 1 (0.03 > 0.02) and sample 2 (0.01 > 0.005), of the 3 with a bound
    assert_allclose(m["slip_bound_exceeded_fraction"], [2 / 3, 1 / 2])
    assert_allclose(m["slip_error_rms"], np.sqrt((0.01**2 + 0.03**2) / 2), rtol=1e-12)
    # a larger delta* holds more samples; the oracle's traces have none of these metrics
    wide = per_run_metrics(tr, spec._replace(slip_tolerance=1.0))
    assert_allclose(wide["slip_bound_within_tolerance_fraction"], [3 / 4, 1.0])
    assert not set(ESTIMATOR_METRICS) & set(per_run_metrics(replace(tr, slip_bound=None), spec))
