"""Issue 20, the simulator's side: the bounded slip estimate error, the metrics
``slip_error_max`` and ``ellipsoid_exit_fraction``, and the adversarial estimates."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

import slipbench
from slipbench.closedloop.adversary import (
    SIGNS,
    boundary_points,
    run_adversarial,
    worst_estimate,
)
from slipbench.closedloop.controllers import make_controller
from slipbench.closedloop.controllers.base import ControllerContext
from slipbench.closedloop.metrics import METRICS, per_run_metrics, summarize_runs
from slipbench.closedloop.simulate import NOISE_COLUMNS, run_noise, simulate
from slipbench.closedloop.traces import MetricSpec
from slipbench.experiments.prepare import prepare

from ..conftest import PAPER_YAML
from .engine.test_kernel import _assert_same
from .test_metrics import make_traces

KEY = "simulation.noise.slip_error_bound"
SLIP_STD, BOUND = 0.05, 0.02  # the bound cuts most draws (|N(0, 0.05)| > 0.02: 69 %)


def _prepared(name="slip_compensated", **over):
    cfg = slipbench.load_config(
        PAPER_YAML,
        {"trajectory.duration": 10.0, "simulation.noise.slip_std": SLIP_STD, **over},
    )
    return prepare(cfg, [name])


def _controller(prep, gains, name="slip_compensated"):
    return make_controller(name, prep.controllers[name], ControllerContext.from_gains(gains))


def _with_engine(sc, engine):
    return dataclasses.replace(sc, engine=engine)


# ------------------------------------------------------------------------ the clip semantics


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_the_error_is_clipped_to_the_bound_then_the_estimate_into_the_design_box(
    paper_gains, engine
):
    prep = _prepared(**{KEY: BOUND})
    sc = _with_engine(prep.scenario, engine)
    assert sc.slip_error_bound == BOUND
    runs = 6
    z = run_noise(11, runs, sc.steps)
    tr = simulate(sc, _controller(prep, paper_gains), runs, 11, noise=z)
    assert tr.engine == engine
    lo, hi = sc.slip_bounds
    slip = tr.slip  # (N, n, 2)
    error = SLIP_STD * z[..., 3:5]
    expected = np.clip(slip + np.clip(error, -BOUND, BOUND), lo, hi)
    np.testing.assert_array_equal(tr.slip_est, expected)
    # both clips act in this scenario: the bound on most draws, the box where the true slip is
    # within the bound of the box's edge (the paper's slip touches 0.1 and 0.3)
    assert (np.abs(error) > BOUND).mean() > 0.5
    assert tr.slip_clipped.sum() > 0
    # the design-box clips counted are those of the bounded estimate
    raw = slip + np.clip(error, -BOUND, BOUND)
    np.testing.assert_array_equal(tr.slip_clipped, (np.clip(raw, lo, hi) != raw).sum(axis=(0, 2)))


def test_absent_bound_is_todays_unbounded_gaussian(paper_gains):
    prep = _prepared()
    sc = prep.scenario
    assert sc.slip_error_bound == np.inf
    runs = 4
    z = run_noise(5, runs, sc.steps)
    for engine in ("numpy", "compiled"):
        tr = simulate(_with_engine(sc, engine), _controller(prep, paper_gains), runs, 5, noise=z)
        lo, hi = sc.slip_bounds
        # bit for bit the estimate of before the key existed
        today = np.clip(tr.slip + SLIP_STD * z[..., 3:5], lo, hi)
        np.testing.assert_array_equal(tr.slip_est, today)


@pytest.mark.parametrize("bound", [0.0, 0.003, BOUND])
def test_slip_error_max_is_within_the_bound(paper_gains, bound):
    prep = _prepared(**{KEY: bound})
    sc = prep.scenario
    metric_spec = sc.metric_spec(paper_gains.P, prep.spec.error_max)
    for engine in ("numpy", "compiled"):
        tr = simulate(
            _with_engine(sc, engine), _controller(prep, paper_gains), 8, 2, metric_spec=metric_spec
        )
        got = per_run_metrics(tr, metric_spec)["slip_error_max"]
        # |i_est - i| after both clips; (i + d) - i differs from d by a rounding of i
        assert (got <= bound + 4 * np.finfo(float).eps).all(), got
        assert (got >= bound - 4 * np.finfo(float).eps).all(), got  # 69 % of draws reach it
        assert_allclose(got, np.abs(tr.slip_est - tr.slip).max(axis=(0, 2)), rtol=0, atol=0)


def test_unbounded_slip_error_max_is_the_largest_gaussian_error(paper_gains):
    prep = _prepared()
    sc = prep.scenario
    metric_spec = sc.metric_spec(paper_gains.P, prep.spec.error_max)
    tr = simulate(
        _with_engine(sc, "compiled"), _controller(prep, paper_gains), 8, 2, metric_spec=metric_spec
    )
    got = per_run_metrics(tr, metric_spec)["slip_error_max"]
    assert (got > 2 * BOUND).all()  # 200 draws of N(0, 0.05) per run: beyond any bound above
    assert_allclose(got, np.abs(tr.slip_est - tr.slip).max(axis=(0, 2)), rtol=0, atol=0)


# ------------------------------------------------------------------------- the engines agree


@pytest.mark.parametrize("name", ["slip_compensated", "adaptive", "ltv_slip_compensated"])
def test_the_engines_agree_with_a_bound(paper_gains, name):
    prep = _prepared(name, **{KEY: BOUND, "simulation.initial_error": [0.3, -0.35, 0.25]})
    sc = prep.scenario
    runs = 10
    z = run_noise(7, runs, sc.steps)
    z[40, 0, 3] = np.inf  # an infinite draw: the bound holds it at +BOUND
    z[60, 1, 4] = np.nan  # a NaN draw: NaN in, NaN out, the run breaks down (as unbounded)
    metric_spec = sc.metric_spec(paper_gains.P, prep.spec.error_max)
    ctrl = _controller(prep, paper_gains, name)
    ref = simulate(_with_engine(sc, "numpy"), ctrl, runs, 7, noise=z, metric_spec=metric_spec)
    comp = simulate(_with_engine(sc, "compiled"), ctrl, runs, 7, noise=z, metric_spec=metric_spec)
    assert (ref.engine, comp.engine) == ("numpy", "compiled")
    _assert_same(ref, comp)  # traces, counts and every streamed sum (the new columns too)
    assert ref.slip_est[40, 0, 0] == min(ref.slip[40, 0, 0] + BOUND, sc.slip_bounds[1])
    a, b = per_run_metrics(ref, metric_spec), per_run_metrics(comp, metric_spec)
    for m in ("slip_error_max", "ellipsoid_exit_fraction"):
        np.testing.assert_array_equal(a[m], b[m], err_msg=m)
    assert np.isfinite(a["ellipsoid_exit_fraction"]).all()  # e(0) is inside E(P)
    assert a["ellipsoid_exit_fraction"][1] == 1.0  # run 1 broke down: it left E(P)


# --------------------------------------------------------------- ellipsoid_exit_fraction


P4 = np.eye(3) * 4.0  # e'Pe <= 1 iff |e| <= 0.5


def _exit_traces():
    inside, outside = [0.1, 0.0, 0.0], [0.6, 0.0, 0.0]
    nan = [np.nan] * 3
    e = np.array(
        [
            # run 0 starts inside and leaves; run 1 never starts inside (and stays out);
            # run 2 stays inside; run 3 starts outside, comes in (not counted either);
            # run 4 starts inside and breaks down (a non-finite sample stops it: it left);
            # run 5 starts inside, is stopped inside (NaN after the stop is no sample)
            [inside, outside, inside, outside, inside, inside],
            [outside, outside, inside, inside, inside, inside],
            [inside, outside, inside, inside, nan, nan],
            [inside, outside, inside, inside, nan, nan],
        ]
    )  # (N + 1 = 4, n = 6, 3)
    wheels = np.ones((3, 6, 2))
    return make_traces(e, wheels, diverged_at=[4, 4, 4, 4, 2, 1])


def test_ellipsoid_exit_fraction_by_hand():
    tr = _exit_traces()
    spec = MetricSpec.of(P4, [1.0, 1.0, 1.0], 2.5, 0.1, 5.0)
    m = per_run_metrics(tr, spec)
    np.testing.assert_array_equal(
        m["ellipsoid_exit_fraction"], [1.0, np.nan, 0.0, np.nan, 1.0, 0.0]
    )
    s = summarize_runs(m, tr.diverged)["ellipsoid_exit_fraction"]
    # over the runs that started inside, the stopped ones included (runs 0, 2, 4, 5)
    assert s.runs == 4
    assert s.mean == pytest.approx(2 / 4)
    # a share of runs counts the stopped runs (as diverged_fraction), others do not
    assert summarize_runs(m, tr.diverged)["rms_e_x"].runs == 4


def test_ellipsoid_exit_fraction_is_na_when_no_run_started_inside():
    from slipbench.report.tables import cell, metrics_json

    tr = _exit_traces()
    spec = MetricSpec.of(P4 * 100.0, [1.0, 1.0, 1.0], 2.5, 0.1, 5.0)  # |e| <= 0.05: none
    s = summarize_runs(per_run_metrics(tr, spec), tr.diverged)
    assert s["ellipsoid_exit_fraction"].runs == 0
    assert np.isnan(s["ellipsoid_exit_fraction"].mean)
    assert cell(s["ellipsoid_exit_fraction"]) == "n/a"
    assert '"mean": null' in metrics_json({"x": s}, {})


def test_the_new_metrics_are_in_the_tables():
    assert {"slip_error_max", "ellipsoid_exit_fraction"} <= set(METRICS)
    for name in ("slip_error_max", "ellipsoid_exit_fraction"):
        unit, text = METRICS[name]
        assert unit == "-"
        assert text
    assert "certified design" in METRICS["ellipsoid_exit_fraction"][1]


def test_the_kernel_streams_the_exit_rule_of_the_reference(paper_gains):
    # e(0) near the boundary of E(P) and large noise: some runs leave, some do not
    e0 = boundary_points(paper_gains.P, [[1.3, 0.95, -0.7]], 0.98)[0].tolist()
    prep = _prepared(**{"simulation.initial_error": e0})
    sc = prep.scenario
    metric_spec = sc.metric_spec(paper_gains.P, prep.spec.error_max)
    z = run_noise(3, 16, sc.steps)
    ctrl = _controller(prep, paper_gains)
    ref = simulate(_with_engine(sc, "numpy"), ctrl, 16, 3, noise=z, metric_spec=metric_spec)
    comp = simulate(_with_engine(sc, "compiled"), ctrl, 16, 3, noise=z, metric_spec=metric_spec)
    _assert_same(ref, comp)
    exits = per_run_metrics(comp, metric_spec)["ellipsoid_exit_fraction"]
    assert (exits == 1.0).any(), exits
    assert (exits == 0.0).any(), exits
    np.testing.assert_array_equal(
        exits, per_run_metrics(ref, metric_spec)["ellipsoid_exit_fraction"]
    )


# ---------------------------------------------------------------- adversarial estimates


def test_worst_estimate_picks_the_sign_pattern_with_the_largest_next_level(paper_gains):
    prep = _prepared("adaptive")
    sc = prep.scenario
    ctrl = _controller(prep, paper_gains, "adaptive")
    P = paper_gains.P
    e0 = boundary_points(P, np.random.default_rng(0).standard_normal((5, 3)), 0.9)
    run = run_adversarial(sc, ctrl, P, 0.0, e0, steps=1)  # only for the poses at sample 0
    theta = sc.ref_poses[0, 2] - e0[:, 2]
    pose = np.column_stack(
        [
            sc.ref_poses[0, 0] - (np.cos(theta) * e0[:, 0] - np.sin(theta) * e0[:, 1]),
            sc.ref_poses[0, 1] - (np.sin(theta) * e0[:, 0] + np.cos(theta) * e0[:, 1]),
            theta,
        ]
    )
    assert_allclose(run.e_true[0], e0, atol=1e-12)
    slip = np.broadcast_to(sc.slip[0], (5, 2))
    est, level = worst_estimate(sc, ctrl, P, 0, pose, slip, 0.05)
    from slipbench.design import model

    e = model.tracking_error(sc.ref_poses[0], pose)
    lo, hi = sc.slip_bounds
    each = []
    for s in SIGNS:
        tried = np.clip(slip + 0.05 * s, lo, hi)
        wheels = np.clip(ctrl(e, sc.ref_wheels[0], tried).wheels, 0.0, sc.max_wheel_speed)
        nxt = model.zoh_step(pose, wheels, slip, sc.wheel_base, sc.sample_time)
        en = model.tracking_error(sc.ref_poses[1], nxt)
        each.append(np.einsum("ni,ij,nj->n", en, P, en))
    each = np.array(each)
    assert_allclose(level, each.max(axis=0), rtol=1e-12)
    assert np.all((np.abs(np.abs(est - slip) - 0.05) < 1e-12) | (est == lo) | (est == hi))


def test_nominal_paper_design_leaves_its_ellipsoid_under_adversarial_estimates(paper_gains):
    """The nominal design far beyond its delta* (about 0.01 on the paper config at T_m = 0.1 s,
    issue 20): e(0) at 0.9 times boundary points of E(P), the estimate error at +-0.1 with the
    sign chosen to push e'Pe up -- runs leave E(P).  With exact estimates none does (the
    certified invariance), so it is the estimate error that takes them out."""
    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 10.0})
    prep = prepare(cfg, ["adaptive"])
    sc = prep.scenario
    ctrl = _controller(prep, paper_gains, "adaptive")
    P = paper_gains.P
    e0 = boundary_points(P, np.random.default_rng(0).standard_normal((16, 3)), 0.9)
    assert_allclose(np.einsum("ni,ij,nj->n", e0, P, e0), 0.81)
    exact = run_adversarial(sc, ctrl, P, 0.0, e0)
    assert exact.started_inside.all()
    assert not exact.left.any(), np.nanmax(exact.level)
    attacked = run_adversarial(sc, ctrl, P, 0.1, e0)
    assert attacked.started_inside.all()
    assert attacked.left.any(), np.nanmax(attacked.level)
    # the estimates are the true slip +-0.1, clipped into the design box
    lo, hi = sc.slip_bounds
    err = np.abs(attacked.slip_est - sc.slip[: attacked.slip_est.shape[0], None, :])
    ok = np.isnan(attacked.slip_est) | (np.abs(err - 0.1) < 1e-12)
    ok |= (attacked.slip_est == lo) | (attacked.slip_est == hi)
    assert ok.all()


@pytest.mark.slow
def test_a_robust_design_stays_in_its_ellipsoid_under_adversarial_bounded_estimates():
    """Issue 20, the other way: the design robust to |i - i_hat| <= 0.01, the estimate error
    bounded at 0.01 with its sign chosen to push e'Pe up, 1000 runs from 0.99 times boundary
    points of its E(P): no run leaves E(P) (the invariance its certificate claims, here on the
    nonlinear plant, which the certificate does not cover: a check, not a proof)."""
    delta = 0.01
    cfg = slipbench.load_config(
        PAPER_YAML, {"trajectory.duration": 10.0, "design.slip_estimate_error": delta}
    )
    gains = slipbench.synthesize(cfg)
    assert gains.certificate.passed
    prep = prepare(cfg, ["adaptive"])
    ctrl = _controller(prep, gains, "adaptive")
    P = gains.P
    e0 = boundary_points(P, np.random.default_rng(1).standard_normal((1000, 3)), 0.99)
    attacked = run_adversarial(prep.scenario, ctrl, P, delta, e0)
    assert attacked.started_inside.all()
    assert not attacked.left.any(), np.nanmax(attacked.level)
    # the attack is real: at ten times the bound the same runs do leave
    assert run_adversarial(prep.scenario, ctrl, P, 10 * delta, e0[:64]).left.any()


def test_run_adversarial_refuses_a_per_run_slip_without_slip():
    cfg = slipbench.load_config(
        PAPER_YAML,
        {
            "trajectory.duration": 2.0,
            "simulation.slip": {"kind": "random_walk", "start": [0.2, 0.2], "step_std": 0.01},
        },
    )
    prep = prepare(cfg, ["canudas"])
    with pytest.raises(ValueError, match="pass slip="):
        run_adversarial(prep.scenario, None, np.eye(3), 0.01, np.zeros((1, 3)))


def test_noise_columns_are_unchanged():
    # the bound adds no draw: every run's noise (and so every result without it) is as before
    assert NOISE_COLUMNS == ("x", "y", "theta", "slip_r", "slip_l", "walk_r", "walk_l")


@pytest.mark.parametrize("bound", [None, BOUND])
def test_a_compare_in_chunks_gives_the_same_new_metrics(paper_gains, monkeypatch, bound):
    import slipbench.experiments.compare as cmp
    from slipbench.experiments.requests import MonteCarlo

    e0 = boundary_points(paper_gains.P, [[1.3, 0.95, -0.7]], 0.98)[0].tolist()
    over = {"simulation.initial_error": e0} | ({} if bound is None else {KEY: bound})
    prep = _prepared(**over)
    whole = cmp.run_compare(prep, paper_gains, MonteCarlo(16, 3))
    monkeypatch.setattr(cmp, "CHUNK_RUNS", 5)  # 16 runs in chunks of 5, 5, 5, 1
    chunked = cmp.run_compare(prep, paper_gains, MonteCarlo(16, 3))
    assert chunked.traces["slip_compensated"].runs == 5  # the first chunk's: it did chunk
    for m in ("slip_error_max", "ellipsoid_exit_fraction"):
        a, b = whole.per_run["slip_compensated"][m], chunked.per_run["slip_compensated"][m]
        np.testing.assert_array_equal(a, b, err_msg=m)
        assert whole.summaries["slip_compensated"][m] == chunked.summaries["slip_compensated"][m]
    exits = whole.summaries["slip_compensated"]["ellipsoid_exit_fraction"]
    assert exits.runs == 16
    assert 0.0 < exits.mean < 1.0, exits
