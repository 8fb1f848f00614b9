"""Scheduling weights: the multilinear ones and the paper's LP (42)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.testing import assert_allclose

from slipbench.design import model
from slipbench.design.scheduling import blend, lp_weights, multilinear_weights

LO = np.array([0.4, 0.4, 0.1, 0.1])
HI = np.array([1.5, 1.5, 0.3, 0.3])
VERTS = model.gamma_vertices([0.4, 1.5], [0.1, 0.3])

unit = arrays(np.float64, (7, 4), elements=st.floats(0, 1))


@settings(max_examples=100, deadline=None)
@given(t=unit)
def test_multilinear_weights_are_a_partition_of_unity_reproducing_gamma(t):
    gamma = LO + t * (HI - LO)
    w = multilinear_weights(gamma, LO, HI)
    assert w.shape == (7, 16)
    assert np.all(w >= 0)
    assert_allclose(w.sum(axis=-1), 1.0, rtol=0, atol=1e-12)
    assert_allclose(w @ VERTS, gamma, rtol=0, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(t=unit, dt=arrays(np.float64, (7, 4), elements=st.floats(-1, 1)))
def test_multilinear_weights_are_lipschitz_continuous(t, dt):
    eps = 1e-6
    g0 = LO + t * (HI - LO)
    g1 = np.clip(g0 + eps * dt * (HI - LO), LO, HI)
    w0, w1 = multilinear_weights(g0, LO, HI), multilinear_weights(g1, LO, HI)
    # each weight is a product of 4 factors in [0, 1], each 1-Lipschitz in the scaled coordinate
    assert np.abs(w1 - w0).max() <= 4 * eps + 1e-12


def test_multilinear_weights_at_vertices_are_indicators():
    assert_allclose(multilinear_weights(VERTS, LO, HI), np.eye(16), atol=0)


def test_multilinear_interpolation_reproduces_A_gamma_exactly():
    rng = np.random.default_rng(0)
    gamma = rng.uniform(LO, HI, (100, 4))
    for kind in ("paper", "jacobian"):
        A = blend(multilinear_weights(gamma, LO, HI), model.lpv_A(VERTS, 0.5, 0.1, kind))
        assert_allclose(A, model.lpv_A(gamma, 0.5, 0.1, kind), rtol=0, atol=1e-14)


def test_degenerate_axis_puts_weight_on_lo():
    lo, hi = LO.copy(), HI.copy()
    hi[2] = lo[2]
    w = multilinear_weights(np.array([1.0, 1.0, 0.1, 0.2]), lo, hi)
    assert_allclose(w.sum(), 1.0)
    hi_i_r = [j for j in range(16) if (j >> 1) & 1]
    assert_allclose(w[hi_i_r], 0.0)


def test_lp_weights_satisfy_42_but_need_not_reproduce_gamma():
    rng = np.random.default_rng(1)
    gamma = rng.uniform(LO, HI, (20, 4))
    A_v = model.lpv_A(VERTS, 0.5, 0.1)
    A_g = model.lpv_A(gamma, 0.5, 0.1)
    lam = lp_weights(A_g, A_v)
    assert np.all(lam >= -1e-12)
    assert_allclose(lam.sum(axis=-1), 1.0, atol=1e-9)
    assert_allclose(blend(lam, A_v), A_g, atol=1e-9)
    # non-uniqueness: the LP answer is not the multilinear one, and misses gamma itself
    assert np.abs(lam @ VERTS - gamma).max() > 1e-2


def test_lp_weights_at_a_vertex_reproduce_its_matrix():
    A_v = model.lpv_A(VERTS, 0.5, 0.1)
    lam = lp_weights(A_v[5], A_v)
    assert_allclose(blend(lam, A_v), A_v[5], atol=1e-9)


def _paper_lp():
    from slipbench.config import load_config
    from slipbench.design.scheduling import LPTable
    from slipbench.design.spec import DesignSpec

    from ..conftest import PAPER_YAML

    spec = DesignSpec.from_config(load_config(PAPER_YAML))
    A_v = spec.A(spec.vertices)
    return spec, A_v, LPTable(A_v)


def test_the_exact_lp_solution_is_a_vertex_of_the_feasible_set_like_highs():
    from slipbench.design.scheduling import exact_lp_weights, lp_points

    spec, A_v, table = _paper_lp()
    rng = np.random.default_rng(5)
    gamma = rng.uniform(spec.gamma_lo, spec.gamma_hi, (300, 4))
    A = spec.A(gamma)
    w = exact_lp_weights(A, table)
    oracle = lp_weights(A[:40], A_v)  # HiGHS: the LP is feasible there too
    assert not np.isnan(oracle).any()
    cols = np.vstack([lp_points(A_v).T, np.ones(16)])  # (3, 16): the equality rows of (42)
    assert_allclose(w @ lp_points(A_v), lp_points(A), rtol=0, atol=1e-12)  # feasibility residual
    assert_allclose(w.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert (w >= 0).all()
    support = w > 0
    assert support.sum(axis=1).max() <= 4
    for row in support:  # a basic solution: the columns of its support are independent
        assert np.linalg.matrix_rank(cols[:, row]) == row.sum()


def test_the_exact_lp_solution_is_continuous_in_gamma():
    from slipbench.design.scheduling import exact_lp_weights

    spec, _, table = _paper_lp()
    rng = np.random.default_rng(6)
    g = rng.uniform(spec.gamma_lo, spec.gamma_hi, (200, 4))
    step = 1e-7 * (spec.gamma_hi - spec.gamma_lo)
    w0 = exact_lp_weights(spec.A(g), table)
    w1 = exact_lp_weights(spec.A(np.clip(g + step, spec.gamma_lo, spec.gamma_hi)), table)
    assert np.abs(w1 - w0).max() < 1e-5  # a jump would be O(1)


def test_the_exact_lp_handles_a_degenerate_speed_range():
    from slipbench.config import load_config
    from slipbench.design.scheduling import LPTable, exact_lp_weights, lp_points
    from slipbench.design.spec import DesignSpec

    from ..conftest import PAPER_YAML

    spec = DesignSpec.from_config(load_config(PAPER_YAML, {"design.wheel_speed_ref": [1.0, 1.0]}))
    A_v = spec.A(spec.vertices)
    g = np.random.default_rng(7).uniform(spec.gamma_lo, spec.gamma_hi, (100, 4))
    w = exact_lp_weights(spec.A(g), LPTable(A_v))
    assert_allclose(w @ lp_points(A_v), lp_points(spec.A(g)), rtol=0, atol=1e-12)


def test_the_compiled_lp_construction_equals_the_numpy_one():
    from slipbench.closedloop.controllers.adaptive import lp_weights_batch
    from slipbench.closedloop.engine.compiler import compiled
    from slipbench.design.scheduling import exact_lp_weights_at, lp_points

    spec, _, table = _paper_lp()
    rng = np.random.default_rng(7)
    pts = lp_points(spec.A(rng.uniform(spec.gamma_lo, spec.gamma_hi, (500, 4))))
    pts = np.vstack([pts, [[1e3, 1e3]]])  # outside the hull: NaN in both
    out = np.empty((pts.shape[0], 16))
    tri = (table.origin, table.inverse, table.simplices.astype(np.int64))
    compiled(lp_weights_batch)(pts, *tri, out)
    ref = exact_lp_weights_at(pts, table)
    np.testing.assert_array_equal(np.isnan(out), np.isnan(ref))
    assert_allclose(np.nan_to_num(out), np.nan_to_num(ref), rtol=0, atol=1e-15)
