"""The certificate, closed: delta* holds the estimator's bound, and the advice it gives."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import slipbench
from slipbench.experiments.estimate_bound import (
    PERCENTILE,
    BoundAdvice,
    advise_bound,
    estimator_lines,
    metric_spec_of,
)
from slipbench.experiments.prepare import prepare

from ..conftest import PAPER_YAML


class _Traces:
    def __init__(self, bound):
        self.slip_bound = bound


def test_the_advice_is_the_percentile_of_every_controllers_bound_rounded_up():
    a = np.linspace(0.0, 0.1, 101)[:, None, None] * np.ones((1, 2, 2))  # (101, 2 runs, 2)
    b = a.copy()
    b[-1] = np.inf  # void: no bound, left out
    b[0, 0] = np.nan  # a stopped run
    advice = advise_bound(
        {"x": _Traces(a), "y": _Traces(b), "oracle": _Traces(None)}, 0.012, (0.1, 0.3)
    )
    finite = np.concatenate([a.max(-1).ravel(), b.max(-1).ravel()])
    finite = finite[np.isfinite(finite)]
    assert advice.samples == finite.size == 202 + 200 - 1
    assert advice.delta == pytest.approx(np.percentile(finite, PERCENTILE), rel=1e-12)
    assert advice.possible
    line = advice.line()
    assert "advice: --set design.slip_estimate_error=0.095 " in line, line  # 0.0947..., up
    assert advise_bound({"oracle": _Traces(None)}, 0.012, (0.1, 0.3)) is None


@pytest.mark.parametrize(
    ("delta", "needle"),
    [
        (0.01, "this design tolerates it"),
        (0.012345, "design.slip_estimate_error=0.0124 "),
        (
            0.25,
            "no robust design tolerates it (design.slip_estimate_error must be below the slip "
            "range's width 0.2)",
        ),
    ],
)
def test_the_advice_says_what_the_design_can_do(delta, needle):
    line = BoundAdvice(delta, 10, 0.012, 0.2).line()
    assert needle in line, line
    assert "\n" not in line


def test_delta_star_holds_only_an_estimators_bound(paper_gains):
    prep = prepare(PAPER_YAML, ["canudas"])
    assert math.isinf(metric_spec_of(prep, paper_gains).slip_tolerance)
    assert estimator_lines(prep.scenario, math.inf) == ()
    over = {"simulation.estimator": "ekf"}
    prep = prepare(slipbench.load_config(PAPER_YAML, over), ["canudas"])
    watch = metric_spec_of(prep, paper_gains)
    assert watch.slip_tolerance == pytest.approx(paper_gains.slip_error_tolerated, rel=1e-12)
    assert watch.slip_tolerance == pytest.approx(0.01203, abs=5e-6)  # the paper design's delta*
    (line,) = estimator_lines(prep.scenario, watch.slip_tolerance)
    assert line.startswith("estimator: ekf (simulation.sensors); delta(k) = 3 sigma")
    assert "not guaranteed" in line
    assert "delta* = 0.01203" in line
    sc = replace(prep.scenario, estimator=None, sensors=None)
    assert estimator_lines(sc, 0.01) == ()


#: Better sensors and a slip rate matched to the paper's slip (as the gallery's example).
PRECISE = {
    "simulation.sensors.encoders.counts_per_revolution": 8192,
    "simulation.sensors.gyro.noise_std": 0.0005,
    "simulation.sensors.gyro.noise_bound": 0.0015,
    "simulation.sensors.speed_source.noise_std": 0.002,
    "simulation.sensors.speed_source.noise_bound": 0.005,
    "simulation.estimator_options.slip_rate": 0.05,
    "simulation.estimator_options.slip_rate_std": 0.01,
}
SHORT = {"trajectory.duration": 20.0, "simulation.engine": "numpy"}


@pytest.mark.slow
def test_the_advice_applied_certifies_and_the_robust_design_holds_its_ellipsoid(paper_gains):
    over = {**SHORT, **PRECISE, "simulation.estimator": "interval"}
    res = slipbench.compare(
        slipbench.load_config(PAPER_YAML, over), paper_gains, runs=4, controllers=["adaptive"]
    )
    advice = res.bound_advice()
    share = res.summaries["adaptive"]["slip_bound_within_tolerance_fraction"].mean
    assert advice.delta > res.slip_tolerance  # the paper design does not tolerate this bound
    assert advice.possible
    assert share < 0.6
    robust = slipbench.load_config(
        PAPER_YAML, {**over, "design.slip_estimate_error": advice.advised}
    )
    gains = slipbench.synthesize(robust)  # measured: delta 0.0174, delta* 0.0300, mu 317
    assert gains.certificate.passed
    assert gains.slip_error_tolerated >= advice.advised
    again = slipbench.compare(robust, gains, runs=4, controllers=["adaptive"])
    table = again.summaries["adaptive"]
    assert table["slip_bound_within_tolerance_fraction"].mean >= 0.95  # its delta* >= p95
    assert table["slip_bound_exceeded_fraction"].mean == 0.0
    assert table["ellipsoid_exit_fraction"].mean == 0.0  # E(P) held in every run


@pytest.mark.slow
def test_the_advice_on_the_default_sensors_is_refused_by_synth_in_so_many_words(paper_gains):
    from slipbench.errors import DesignInfeasible

    over = {**SHORT, "simulation.estimator": "ekf"}
    res = slipbench.compare(
        slipbench.load_config(PAPER_YAML, over), paper_gains, runs=4, controllers=["adaptive"]
    )
    advice = res.bound_advice()
    assert advice.possible  # below the range's width 0.2: synth can be asked
    assert advice.advised > 0.05  # measured 0.085: the EKF's 3 sigma on the default sensors
    robust = slipbench.load_config(
        PAPER_YAML, {**over, "design.slip_estimate_error": advice.advised}
    )
    with pytest.raises(DesignInfeasible, match="has no solution for any S-procedure rate"):
        slipbench.synthesize(robust)
