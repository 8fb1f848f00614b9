"""WPILib's LTV unicycle controller: gains against an independent Riccati iteration, commands
against the formula, the table against direct solves."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slipbench.closedloop.controllers import make_controller
from slipbench.closedloop.controllers.base import ControllerContext
from slipbench.closedloop.controllers.ltv import LTVParams, LTVUnicycle, ltv_gain
from slipbench.design import model

Q_TOL, R_EFF = (0.0625, 0.125, 2.0), (1.0, 2.0)


def _riccati_iteration(v: float, T: float) -> np.ndarray:
    """K of the discrete LQR by a doubling iteration, from the continuous model by series (an
    independent route: no scipy, no closed form of the hold)."""
    A = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, v], [0.0, 0.0, 0.0]])
    B = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    Ad, acc, term = np.eye(3), np.eye(3) * T, np.eye(3) * T
    for k in range(2, 12):  # expm(A T) and int_0^T expm(A s) ds by their power series
        Ad = Ad + np.linalg.matrix_power(A * T, k - 1) / np.prod(np.arange(1, k))
        term = term @ (A * T) / k
        acc = acc + term
    Bd = acc @ B
    Q = np.diag(1.0 / np.array(Q_TOL) ** 2)
    R = np.diag(1.0 / np.array(R_EFF) ** 2)
    # the structure-preserving doubling algorithm (quadratic convergence, also where the
    # lateral mode is nearly uncontrollable and plain value iteration crawls)
    Ak, G, H = Ad.copy(), Bd @ np.linalg.solve(R, Bd.T), Q.copy()
    for _ in range(200):
        M = np.linalg.inv(np.eye(3) + G @ H)
        Ak, G, H_next = Ak @ M @ Ak, G + Ak @ M @ G @ Ak.T, H + Ak.T @ H @ M @ Ak
        done = np.abs(H_next - H).max() <= 1e-15 * np.abs(H_next).max()
        H = 0.5 * (H_next + H_next.T)
        if done:
            break
    return np.linalg.solve(R + Bd.T @ H @ Bd, Bd.T @ H @ Ad)


@pytest.mark.parametrize(("v", "T"), [(1.0, 0.1), (0.4, 0.02), (1.5, 0.01), (1e-6, 0.05)])
def test_gain_equals_an_independent_riccati_iteration(v, T):
    K = ltv_gain(v, T, Q_TOL, R_EFF)
    ref = _riccati_iteration(max(v, 1e-4), T)
    assert_allclose(K, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_the_table_is_within_1e_6_of_direct_solves():
    c = LTVUnicycle(0.5, 0.1, Q_TOL, R_EFF, speed_range=(0.4, 1.5))
    assert c._table is not None
    v = np.random.default_rng(0).uniform(0.4, 1.5, 60)
    direct = np.stack([ltv_gain(x, 0.1, Q_TOL, R_EFF) for x in v])
    scale = np.abs(direct).max(axis=(1, 2), keepdims=True)
    assert (np.abs(c.gains(v) - direct) / scale).max() <= 1e-6
    outside = c.gains(np.array([2.0, 0.0]))  # solved directly, |v| < 1e-4 -> 1e-4
    assert_allclose(outside[0], ltv_gain(2.0, 0.1, Q_TOL, R_EFF), rtol=1e-12)
    assert_allclose(outside[1], ltv_gain(1e-4, 0.1, Q_TOL, R_EFF), rtol=1e-12)


@pytest.mark.parametrize("compensate", [False, True])
def test_commands_follow_the_formula(compensate):
    b, T = 0.5, 0.1
    rng = np.random.default_rng(1)
    e = rng.normal(0, 0.1, (20, 3))
    ref = rng.uniform(0.4, 1.5, (20, 2))
    slip = rng.uniform(0.1, 0.3, (20, 2))
    c = LTVUnicycle(b, T, Q_TOL, R_EFF, speed_range=(0.4, 1.5), compensate_slip=compensate)
    cmd = c(e, ref, slip)
    for n in range(20):
        v_ref, w_ref = 0.5 * (ref[n, 0] + ref[n, 1]), (ref[n, 0] - ref[n, 1]) / b
        K = ltv_gain(v_ref, T, Q_TOL, R_EFF)
        du = K @ e[n]
        v, w = v_ref + du[0], w_ref + du[1]
        wheels = np.array([v + 0.5 * b * w, v - 0.5 * b * w])
        if compensate:
            wheels = wheels / (1.0 - slip[n])
        assert_allclose(cmd.wheels[n], wheels, rtol=1e-7)
    assert_allclose(cmd.u, model.virtual_inputs(cmd.wheels, ref, slip, b), rtol=1e-12)


def test_the_registry_builds_both_with_the_design_speed_range():
    verts = model.gamma_vertices([0.4, 1.5], [0.1, 0.3])
    ctx = ControllerContext(0.5, 0.1, 2.5, "paper", None, verts)
    for name, comp in (("ltv_unicycle", False), ("ltv_slip_compensated", True)):
        c = make_controller(name, LTVParams(), ctx)
        assert (c.name, c.compensate_slip, c.speed_range) == (name, comp, (0.4, 1.5))


def test_both_ltv_laws_share_one_table_built_once(monkeypatch):
    import slipbench.closedloop.controllers.ltv as ltv

    ltv.ltv_table.cache_clear()
    calls = []
    solve = ltv.ltv_gain
    monkeypatch.setattr(ltv, "ltv_gain", lambda *a: calls.append(a) or solve(*a))
    a = LTVUnicycle(0.5, 0.1, Q_TOL, R_EFF, speed_range=(0.4, 1.5))
    built = len(calls)
    assert built == 2 * ltv.TABLE_POINTS - 1  # the nodes and the midpoints, once
    b = LTVUnicycle(0.6, 0.1, Q_TOL, R_EFF, speed_range=(0.4, 1.5), compensate_slip=True)
    assert len(calls) == built
    assert b._table is a._table  # the wheel base is not in K
    c = LTVUnicycle(0.5, 0.1, Q_TOL, (1.0, 3.0), speed_range=(0.4, 1.5))
    assert len(calls) == 2 * built
    assert c._table is not a._table
    ltv.ltv_table.cache_clear()
    fresh = LTVUnicycle(0.5, 0.1, Q_TOL, R_EFF, speed_range=(0.4, 1.5))
    np.testing.assert_array_equal(fresh._table[2].c, a._table[2].c)  # the same numbers


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_not_a_knot_is_scipys_cubic_spline_bit_for_bit(seed):
    from scipy.interpolate import CubicSpline

    import slipbench.closedloop.controllers.ltv as ltv

    rng = np.random.default_rng(seed)
    n = (65, 4, 17)[seed]
    x = np.sort(rng.uniform(0.3, 2.0, n))
    y = rng.standard_normal((n, 6)) * [1, 10, 100, 1e-3, 1, 5]
    ref = CubicSpline(x, y, axis=0)
    np.testing.assert_array_equal(ltv.not_a_knot(x, y), ref.c)
    v = rng.uniform(x[0], x[-1], 200)
    spline = ltv.Spline(x, ref.c)
    np.testing.assert_array_equal(spline(v), ref(v))  # the numpy loop's evaluation: scipy's
    assert_allclose(spline.values(v), ref(v), rtol=1e-12, atol=1e-12 * np.abs(y).max())


def test_the_ltv_table_is_scipys_cubic_spline_of_the_direct_solves():
    from scipy.interpolate import CubicSpline

    import slipbench.closedloop.controllers.ltv as ltv

    spline = ltv.ltv_table(0.1, Q_TOL, R_EFF, 0.4, 1.5)[2]
    direct = np.stack([ltv_gain(v, 0.1, Q_TOL, R_EFF) for v in spline.x]).reshape(-1, 6)
    np.testing.assert_array_equal(spline.c, CubicSpline(spline.x, direct, axis=0).c)
