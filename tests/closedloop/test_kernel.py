"""The compiled kernel against the numpy reference loop: same traces, same integers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import slipbench
from slipbench.closedloop.controllers import make_controller, registry
from slipbench.closedloop.simulate import run_noise, simulate
from slipbench.experiments.prepare import prepare

from ..conftest import PAPER_YAML

FIELDS = ("pose", "e_true", "e_meas", "slip_est", "u", "cmd", "wheels")


@pytest.fixture(scope="module")
def gains():
    return slipbench.synthesize(PAPER_YAML)


def _both(gains, name, runs=8, overrides=None, noise=None):
    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 20.0, **(overrides or {})})
    prep = prepare(cfg, [name])
    sc = prep.scenario
    ctrl = make_controller(name, prep.controllers[name], gains.context())
    z = run_noise(3, runs, sc.steps) if noise is None else noise(sc.steps, runs)
    watch = sc.metric_spec(gains.P, prep.spec.error_max)
    ref = simulate(dataclasses.replace(sc, engine="numpy"), ctrl, runs, 3, noise=z, watch=watch)
    comp = simulate(dataclasses.replace(sc, engine="compiled"), ctrl, runs, 3, noise=z, watch=watch)
    return ref, comp


def _assert_same(ref, comp, atol=1e-12):
    for f in FIELDS:
        a, b = getattr(ref, f), getattr(comp, f)
        assert a.shape == b.shape, f
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=f)
        np.testing.assert_allclose(np.nan_to_num(b), np.nan_to_num(a), rtol=0, atol=atol, err_msg=f)
    np.testing.assert_array_equal(comp.slip_clipped, ref.slip_clipped)
    np.testing.assert_array_equal(comp.diverged_at, ref.diverged_at)
    # the kernel streams the per-run sums; the reference computes them from the full traces
    a, b = ref.sums.values, comp.sums.values
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(b, a, rtol=1e-12 if atol else 0.0, atol=atol)
    np.testing.assert_array_equal(comp.sums.diverged_at, ref.sums.diverged_at)


#: lmi_fixed needs a Gamma where one gain for all vertices is feasible (the paper's is not).
NARROW = {
    "design.slip": [0.1, 0.15],
    "simulation.slip": {"kind": "constant", "value": [0.12, 0.12]},
}


@pytest.mark.parametrize("name", registry.names())
def test_the_kernel_reproduces_the_numpy_loop_for_every_controller(gains, name):
    if name == "lmi_fixed":
        narrow = slipbench.synthesize(slipbench.load_config(PAPER_YAML, NARROW))
        _assert_same(*_both(narrow, name, overrides=NARROW))
        return
    _assert_same(*_both(gains, name))


def test_random_walk_slip_per_run(gains):
    over = {"simulation.slip": {"kind": "random_walk", "start": [0.2, 0.2], "step_std": 0.05}}
    _assert_same(*_both(gains, "adaptive", overrides=over))


def test_divergence_at_sample_0_and_nan_injection(gains):
    ref, comp = _both(gains, "canudas", overrides={"simulation.initial_error": [6.0, 0.0, 0.0]})
    assert (ref.diverged_at == 0).all()
    _assert_same(ref, comp)

    def poisoned(steps, runs):
        z = run_noise(4, runs, steps)
        z[50, 0, 0] = np.nan  # a NaN position measurement in run 0
        z[80, 1, 3] = np.inf  # an infinite slip estimate in run 1
        return z

    ref, comp = _both(gains, "adaptive", noise=poisoned)
    _assert_same(ref, comp)
    assert ref.diverged_at[0] <= 51


def test_one_and_two_threads_give_identical_traces(gains):
    import numba

    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        _, one = _both(gains, "adaptive_lp", runs=16)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        _, two = _both(gains, "adaptive_lp", runs=16)
    finally:
        numba.set_num_threads(before)
    _assert_same(one, two, atol=0.0)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_keeping_few_traces_scores_every_run_the_same(gains, engine):
    from slipbench.closedloop.metrics import per_run_metrics

    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 10.0})
    prep = prepare(cfg, ["adaptive"])
    sc = dataclasses.replace(prep.scenario, engine=engine)
    ctrl = make_controller("adaptive", prep.controllers["adaptive"], gains.context())
    watch = sc.metric_spec(gains.P, prep.spec.error_max)
    z = run_noise(5, 12, sc.steps)
    full = simulate(sc, ctrl, 12, 5, noise=z, watch=watch)
    few = simulate(sc, ctrl, 12, 5, noise=z, watch=watch, keep=2)
    assert few.runs == 2
    assert few.sums.runs == 12
    np.testing.assert_array_equal(few.e_true, full.e_true[:, :2])
    np.testing.assert_array_equal(few.sums.values, full.sums.values)
    m_few, m_full = per_run_metrics(few, watch), per_run_metrics(full, watch)
    for name in m_full:
        if name != "step_time_us":
            np.testing.assert_array_equal(m_few[name], m_full[name], err_msg=name)
    with pytest.raises(ValueError, match="watch"):
        simulate(sc, ctrl, 12, 5, noise=z, keep=2)
