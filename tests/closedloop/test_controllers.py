"""The five controllers: formulas, exactness without noise, agreement at vertices, finiteness."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.testing import assert_allclose

from slipbench.closedloop.controllers.adaptive import Adaptive, AdaptiveLP
from slipbench.closedloop.controllers.canudas import Canudas
from slipbench.closedloop.controllers.slip_compensated import SlipCompensated
from slipbench.design import model

B = 0.5


def test_canudas_gains_follow_the_formula():
    e = np.array([[0.1, -0.2, 0.05]])
    ref = np.array([1.2, 0.8])
    v_ref, w_ref = 1.0, 0.8
    k = 2 * 0.6 * np.sqrt(w_ref**2 + 1.0 * v_ref**2)
    v = v_ref * np.cos(0.05) + k * 0.1
    w = w_ref + 1.0 * v_ref * -0.2 + k * 0.05
    cmd = Canudas(B, 0.6, 1.0)(e, ref, np.zeros((1, 2)))
    assert_allclose(cmd.wheels, [[v + B * w / 2, v - B * w / 2]], rtol=1e-14)
    wn = w_ref + v_ref * np.sin(0.05) / 0.05 * -0.2 + k * 0.05
    cmd_nl = Canudas(B, 0.6, 1.0, nonlinear=True)(e, ref, np.zeros((1, 2)))
    assert_allclose(cmd_nl.wheels, [[v + B * wn / 2, v - B * wn / 2]], rtol=1e-14)


def test_slip_compensated_divides_each_wheel_by_one_minus_slip():
    rng = np.random.default_rng(0)
    e, slip = rng.normal(0, 0.1, (8, 3)), rng.uniform(0.1, 0.3, (8, 2))
    ref = np.array([1.0, 1.3])
    base = Canudas(B)(e, ref, slip).wheels
    assert_allclose(SlipCompensated(B)(e, ref, slip).wheels, base / (1 - slip), rtol=1e-14)


def test_virtual_inputs_of_a_command_invert_to_the_command(paper_result):
    rng = np.random.default_rng(1)
    e, slip = rng.normal(0, 0.1, (8, 3)), rng.uniform(0.1, 0.3, (8, 2))
    ref = rng.uniform(0.4, 1.5, (8, 2))
    for ctrl in (
        Canudas(B),
        SlipCompensated(B),
        Adaptive(paper_result.gains, paper_result.vertices, B),
    ):
        cmd = ctrl(e, ref, slip)
        assert_allclose(model.wheel_speeds(cmd.u, ref, slip, B), cmd.wheels, rtol=1e-12)


def test_adaptive_at_a_vertex_uses_that_vertex_gain(paper_result):
    r = paper_result
    ctrl = Adaptive(r.gains, r.vertices, B)
    e = np.array([[0.1, -0.05, 0.02]])
    for j in (0, 6, 11, 15):
        cmd = ctrl(e, r.vertices[j, :2], r.vertices[j : j + 1, 2:])
        assert_allclose(cmd.u[0], r.gains[j] @ e[0], rtol=1e-13)


@pytest.mark.parametrize("vertex", [6, 9])
def test_adaptive_and_adaptive_lp_agree_at_a_vertex(paper_result, vertex):
    """At vertices 6 and 9 alpha_r is extreme, so the LP (42) has the single solution e_j."""
    r = paper_result
    e = np.random.default_rng(2).normal(0, 0.1, (5, 3))
    gamma = np.broadcast_to(r.vertices[vertex], (5, 4))
    a = Adaptive(r.gains, r.vertices, B)(e, gamma[:, :2], gamma[:, 2:])
    lp = AdaptiveLP(r.gains, r.vertices, B, sample_time=0.1)(e, gamma[:, :2], gamma[:, 2:])
    assert_allclose(lp.wheels, a.wheels, rtol=1e-9, atol=1e-12)
    assert_allclose(lp.u, a.u, rtol=1e-9, atol=1e-12)


def test_adaptive_lp_differs_inside_gamma(paper_result):
    """The LP's lambda is a vertex of its solution set, not the multilinear weights."""
    r = paper_result
    rng = np.random.default_rng(3)
    gamma = rng.uniform(r.vertices[0], r.vertices[-1], (20, 4))
    a = Adaptive(r.gains, r.vertices, B)
    lp = AdaptiveLP(r.gains, r.vertices, B, sample_time=0.1)
    assert np.abs(lp.weights(gamma) - a.weights(gamma)).max() > 0.1


batch = st.integers(1, 6)


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_every_controller_returns_finite_wheel_speeds(paper_result, data):
    n = data.draw(batch)
    e = data.draw(arrays(np.float64, (n, 3), elements=st.floats(-2, 2)))
    ref = data.draw(arrays(np.float64, (n, 2), elements=st.floats(0.4, 1.5)))
    slip = data.draw(arrays(np.float64, (n, 2), elements=st.floats(0.1, 0.3)))
    r = paper_result
    for ctrl in (
        Canudas(B),
        Canudas(B, nonlinear=True),
        SlipCompensated(B),
        Adaptive(r.gains, r.vertices, B),
        AdaptiveLP(r.gains, r.vertices, B),
    ):
        cmd = ctrl(e, ref, slip)
        assert cmd.wheels.shape == (n, 2)
        assert np.all(np.isfinite(cmd.wheels)), ctrl.name
        assert np.all(np.isfinite(cmd.u)), ctrl.name


def test_reads_slip_is_what_each_registered_law_does(paper_result):
    """The registry's ``reads_slip`` (which laws compare warns for when their estimate is
    clipped) against the command: it changes with the slip estimate iff the entry says so."""
    from slipbench.closedloop.controllers import ControllerContext, make_controller, registry

    r = paper_result
    ctx = ControllerContext(B, 0.1, 2.5, "paper", r.gains, r.vertices, fixed_gain=r.gains[0])
    rng = np.random.default_rng(4)
    e, ref = rng.normal(0, 0.05, (6, 3)), rng.uniform(0.5, 1.4, (6, 2))
    low, high = np.full((6, 2), 0.12), np.full((6, 2), 0.28)
    for name in registry.names():
        ctrl = make_controller(name, None, ctx)
        moved = np.abs(ctrl(e, ref, high).wheels - ctrl(e, ref, low).wheels).max()
        assert (moved > 1e-6) == registry.get(name).reads_slip, (name, moved)
