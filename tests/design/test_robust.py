"""The guarantee under slip-estimation error (design/robust.py), checked against the nonlinear
law, brute-force maxima over the ellipsoid and the true set sampled point by point."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from slipbench.design import robust as rb
from slipbench.design.model import virtual_inputs, wheel_speeds


def _sphere(P, n=20_000, seed=0):
    """``n`` points of the boundary ``e'Pe = 1`` (uniform on the sphere in ``z = L'e``)."""
    z = np.random.default_rng(seed).normal(size=(n, 3))
    z /= np.linalg.norm(z, axis=1)[:, None]
    return np.linalg.solve(np.linalg.cholesky(P).T, z.T).T


def _brute_gain(P, Acl, w, level=1.0):
    e = np.sqrt(level) * _sphere(P)
    ep = np.einsum("nij,mj->nmi", Acl, e) + w[:, None, :]
    return np.einsum("nmi,ij,nmj->nm", ep, P, ep).max(axis=1) / level


def test_closed_loop_is_the_law_on_the_robot_with_the_true_slip(paper_spec, paper_result):
    """``Acl e + w`` equals the model (14) driven by the wheel speeds the law computes with the
    estimate and the robot turns into virtual inputs with the true slip (exact: it is linear)."""
    rng = np.random.default_rng(1)
    theta = rb.true_set_samples(paper_spec.v_ref_bounds, paper_spec.slip_bounds, 0.02, 200, 3)
    Acl, w, K = rb.closed_loop(paper_spec, paper_result.gains, theta)
    e = rng.normal(scale=0.1, size=(200, 3))
    v, hat, eps = theta[:, :2], theta[:, 2:4], theta[:, 4:]
    slip = hat + eps * (1 - hat)
    u = np.einsum("nij,nj->ni", K, e)
    wheels = wheel_speeds(u, v, hat, paper_spec.wheel_base)
    u_true = virtual_inputs(wheels, v, slip, paper_spec.wheel_base)
    A = paper_spec.A(np.concatenate([v, slip], axis=1))
    expected = np.einsum("nij,nj->ni", A, e) + u_true @ paper_spec.B.T
    assert_allclose(np.einsum("nij,nj->ni", Acl, e) + w, expected, rtol=0, atol=1e-12)


def test_ellipsoid_gain_bounds_the_brute_force_maximum_tightly(paper_spec, paper_result):
    cover = rb.slip_cover(paper_spec.slip_bounds, 0.015, 2)
    Acl, w, _ = rb.closed_loop(paper_spec, paper_result.gains, cover.vertices([0.4, 1.5])[::7])
    P = paper_result.P
    for level in (1.0, 0.05):
        upper = rb.ellipsoid_gain(P, Acl, w, level)
        brute = _brute_gain(P, Acl, w, level)
        assert np.all(upper >= brute * (1 - 1e-12))
        assert_allclose(upper, brute, rtol=1e-4)  # 20 000 samples of the sphere
        _, lower = rb._gain_bounds(P, Acl, w, level)  # a point of the ellipsoid: no duality gap
        assert_allclose(lower, upper, rtol=1e-9)


def test_ellipsoid_gain_without_constant_term_is_the_squared_norm(paper_result):
    rng = np.random.default_rng(2)
    Acl = rng.normal(size=(30, 3, 3))
    P = paper_result.P
    L = np.linalg.cholesky(P)
    M = L.T @ Acl @ np.linalg.inv(L).T
    assert_allclose(
        rb.ellipsoid_gain(P, Acl, np.zeros((30, 3))),
        np.linalg.norm(M, 2, axis=(1, 2)) ** 2,
        rtol=1e-9,
    )


@given(
    delta=st.floats(0.0, 0.3),
    splits=st.integers(1, 6),
    lo=st.floats(-0.2, 0.5),
    width=st.floats(0.0, 0.4),
)
def test_the_cover_contains_every_point_of_the_true_set(delta, splits, lo, width):
    bounds = (lo, lo + width)
    cover = rb.slip_cover(bounds, delta, splits)
    theta = rb.true_set_samples([0.4, 1.5], bounds, delta, 300, seed=splits)
    hat, eps = theta[:, 2:4], theta[:, 4:]
    tol = 1e-12
    inside = (
        (hat[:, None] >= cover.hat[None, :, :, 0] - tol)
        & (hat[:, None] <= cover.hat[None, :, :, 1] + tol)
        & (eps[:, None] >= cover.eps[None, :, :, 0] - tol)
        & (eps[:, None] <= cover.eps[None, :, :, 1] + tol)
    ).all(axis=2)
    assert inside.any(axis=1).all()


def test_split_keeps_the_union_and_shrinks_the_error_range():
    cover = rb.slip_cover((0.1, 0.3), 0.02, 1)
    child = cover.split()
    assert len(child) == 4
    assert_allclose(np.sort(np.unique(child.hat[:, 0])), [0.1, 0.2, 0.3])
    assert np.all(child.eps[:, :, 0] >= cover.eps[0, :, 0] - 1e-15)
    assert np.all(child.eps[:, :, 1] <= cover.eps[0, :, 1] + 1e-15)


def test_inside_a_box_the_gain_never_exceeds_its_vertices(paper_spec, paper_result):
    """The vertex argument: multi-affine dynamics, a convex worst case along each coordinate."""
    cover = rb.slip_cover(paper_spec.slip_bounds, 0.03, 2)
    rng = np.random.default_rng(4)
    P, gains = paper_result.P, paper_result.gains
    for b in range(len(cover)):
        one = rb.SlipCover(
            cover.delta, cover.slip_bounds, cover.hat[b : b + 1], cover.eps[b : b + 1]
        )
        verts = one.vertices(paper_spec.v_ref_bounds)
        Acl, w, _ = rb.closed_loop(paper_spec, gains, verts)
        top = rb.ellipsoid_gain(P, Acl, w).max()
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        inner = rng.uniform(lo, hi, size=(500, 6))
        Acl, w, _ = rb.closed_loop(paper_spec, gains, inner)
        assert rb.ellipsoid_gain(P, Acl, w).max() <= top * (1 + 1e-9)


def test_exact_slip_knowledge_gives_back_the_nominal_design(paper_spec, paper_result):
    a = rb.analyse(paper_spec, paper_result.P, paper_result.gains, 0.0)
    assert a.invariant
    assert not a.refuted
    assert a.ultimate_level == 0.0
    # the certificate's mu bounds (21) at the vertices of Gamma: the same inequality
    assert_allclose(a.mu_homogeneous, paper_result.mu, rtol=1e-6)
    assert a.worst_gain < 1.0


def test_the_paper_design_tolerates_about_one_percent_and_the_bracket_is_tight(
    paper_spec, paper_result
):
    P, gains = paper_result.P, paper_result.gains
    certified, refuted = rb.slip_error_bounds(paper_spec, P, gains)
    assert 0.005 < certified < refuted < 0.02
    assert refuted - certified < 0.1 * certified
    below = rb.analyse(paper_spec, P, gains, certified)
    assert below.invariant
    assert below.ultimate_level <= 1.0
    above = rb.check_invariance(paper_spec, P, gains, refuted)
    assert above.refuted
    assert not above.certified
    # the counterexample is genuine: brute force over the ellipsoid at that theta leaves E(P)
    Acl, w, _ = rb.closed_loop(paper_spec, gains, above.counterexample[None, :])
    assert _brute_gain(P, Acl, w)[0] > 1.0
    _, hat, eps = np.split(above.counterexample, [2, 4])
    slip = hat + eps * (1 - hat)
    assert np.all(np.abs(slip - hat) <= refuted + 1e-12)
    assert np.all(
        (slip >= paper_spec.slip_bounds[0] - 1e-12) & (slip <= paper_spec.slip_bounds[1] + 1e-12)
    )


def test_the_error_ends_up_inside_the_ultimate_level(paper_spec, paper_result):
    """Iterate the worst case of the model from the boundary of E(P): V stays <= 1 and ends
    below r^2 (up to the approach rate) at estimate errors the analysis certifies."""
    P, gains = paper_result.P, paper_result.gains
    delta = 0.005
    a = rb.analyse(paper_spec, P, gains, delta)
    assert a.invariant
    assert 0 < a.ultimate_level < 1
    rng = np.random.default_rng(5)
    e = _sphere(P, 400, seed=6)
    for _ in range(400):
        theta = rb.true_set_samples(
            paper_spec.v_ref_bounds, paper_spec.slip_bounds, delta, 400, rng.integers(1 << 30)
        )
        Acl, w, _ = rb.closed_loop(paper_spec, gains, theta)
        e = np.einsum("nij,nj->ni", Acl, e) + w
        V = np.einsum("ni,ij,nj->n", e, P, e)
        assert V.max() <= 1.0 + 1e-9
    assert V.max() <= a.ultimate_level * (1 + 1e-6)


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf")])
def test_a_meaningless_bound_is_refused(bad):
    with pytest.raises(ValueError, match="finite number >= 0"):
        rb.slip_cover((0.1, 0.3), bad)
