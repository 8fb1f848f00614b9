"""Problem (40) as cvxpy is handed it: the LMIs as written in the paper, the compiled problem
re-used, the delta and the shift forms of (25), and the robust LMIs' data against the closed loop
of design/robust.py."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slipbench.config import load_config
from slipbench.design import robust as rb
from slipbench.design.formulation import INVARIANCE_MARGIN, Problem40, _cover_weights, _robust_data
from slipbench.design.scheduling import multilinear_weights
from slipbench.design.spec import DesignSpec, matrix_sqrt
from slipbench.design.synthesis import synthesize

from ..conftest import PAPER_YAML


def _robust_spec(delta: float, *more: str) -> DesignSpec:
    return DesignSpec.from_config(
        load_config(PAPER_YAML, [f"design.slip_estimate_error={delta}", *more])
    )


def _min_eig(M):
    return np.linalg.eigvalsh(0.5 * (M + M.T)).min()


def test_solution_satisfies_the_lmis_as_written_in_the_paper(paper_result):
    """Rebuild (25), (35), (37), (39) with numpy from S, Y, mu and check them."""
    r, spec = paper_result, paper_result.spec
    S, mu, Y = r.S, r.mu, r.Y
    Qh, Rh, B = matrix_sqrt(spec.Q), matrix_sqrt(spec.R), spec.B
    tol = 1e-7 * mu
    C_all, _ = spec.input_map(spec.vertices)
    for gamma, Yj, C in zip(spec.vertices, Y, C_all, strict=True):
        A = spec.A(gamma)
        z = np.zeros
        M25 = np.block(
            [
                [S, S @ A.T + Yj.T @ B.T, S @ Qh, Yj.T @ Rh],
                [A @ S + B @ Yj, S, z((3, 3)), z((3, 2))],
                [Qh @ S, z((3, 3)), mu * np.eye(3), z((3, 2))],
                [Rh @ Yj, z((2, 3)), z((2, 3)), mu * np.eye(2)],
            ]
        )
        assert _min_eig(M25) >= -tol
        for w in range(2):
            CY = C[w : w + 1] @ Yj
            M35 = np.block([[np.array([[spec.eta_bar**2]]), CY], [CY.T, S]])
            assert _min_eig(M35) >= -1e-8
    assert np.all(np.diag(S) <= np.asarray(spec.error_max) ** 2 + 1e-9)  # (37)
    for psi in spec.performance_vertices:  # (39)
        M39 = np.block([[np.ones((1, 1)), psi[None, :]], [psi[:, None], S]])
        assert _min_eig(M39) >= -1e-8


def test_resolve_reuses_the_compiled_problem(paper_spec, paper_result):
    problem = Problem40()
    first = synthesize(paper_spec, problem=problem)
    second = synthesize(paper_spec, problem=problem)
    assert first.compile_s > 0
    assert second.compile_s == 0.0
    assert second.mu == pytest.approx(paper_result.mu, rel=1e-7)


def test_resolve_with_changed_weights_matches_a_fresh_problem(paper_spec):
    cfg = load_config(PAPER_YAML, ["design.R=[5, 5]"])
    spec5 = DesignSpec.from_config(cfg)
    problem = Problem40()
    synthesize(paper_spec, problem=problem)
    reused = synthesize(spec5, problem=problem)
    fresh = synthesize(spec5)
    assert reused.mu == pytest.approx(fresh.mu, rel=1e-6)
    assert reused.mu < synthesize(paper_spec).mu  # cheaper inputs, lower cost bound


@pytest.mark.parametrize("T", [0.1, 0.05, 0.02, 0.01, 0.005, 0.002])
def test_the_delta_form_certifies_the_paper_design_at_every_control_rate(T):
    cfg = load_config(PAPER_YAML, {"sample_time": T})
    r = synthesize(DesignSpec.from_config(cfg))
    assert r.certificate.passed, r.certificate.failures
    assert r.spec.formulation == "delta"
    if T == 0.1:
        assert r.mu == pytest.approx(147.674, rel=1e-5)


@pytest.mark.parametrize("T", [0.1, 0.05])
def test_delta_and_shift_give_the_same_mu_where_both_certify(T):
    mus = []
    for form in ("delta", "shift"):
        cfg = load_config(PAPER_YAML, {"sample_time": T, "design.formulation": form})
        r = synthesize(DesignSpec.from_config(cfg))
        assert r.certificate.passed
        mus.append(r.mu)
    # the optimum of (40) is unique; the solver reaches it to ~1e-7 relative, and how close
    # follows the CPU's BLAS kernels (1.2e-7 under OPENBLAS_CORETYPE=Nehalem): the
    # regression's tolerance on mu
    assert mus[0] == pytest.approx(mus[1], rel=1e-6)


def test_the_shift_form_as_printed_loses_its_certificate_at_20_ms(monkeypatch):
    """Why delta is the default: (25) as printed is an O(T) difference of O(1) blocks, and
    Clarabel's rungs (all of them) give no certified answer."""
    from slipbench.design.ladder import _CLARABEL_RUNGS, LADDERS

    monkeypatch.setitem(LADDERS, "clarabel", _CLARABEL_RUNGS)
    cfg = load_config(PAPER_YAML, {"sample_time": 0.02, "design.formulation": "shift"})
    r = synthesize(DesignSpec.from_config(cfg))
    assert not r.certificate.passed
    assert "Lyapunov inequality (21) violated" in r.certificate.failures[0]


# ------------------------------------------------------------------ the robust LMIs' data


def test_the_cover_weights_are_those_of_the_estimates_at_the_cover_vertices(paper_spec):
    for splits in (1, 2, 4):
        cover = rb.slip_cover(paper_spec.slip_bounds, 0.02, splits)
        theta = cover.vertices(paper_spec.v_ref_bounds)
        lam = multilinear_weights(theta[:, :4], paper_spec.gamma_lo, paper_spec.gamma_hi)
        assert_allclose(_cover_weights(splits), lam, rtol=0, atol=1e-12)


def _a_point(nx: int, rng):
    """A symmetric positive definite S, 16 Y_j and a mu, drawn with ``rng``."""
    A = rng.normal(size=(3, 3))
    S = A @ A.T + np.eye(3)
    Y = rng.normal(size=((nx - 10) // 6, 2, 3))
    return S, Y, float(rng.uniform(1, 10))


@pytest.mark.parametrize("formulation", ["shift", "delta"])
def test_the_robust_lmis_are_the_closed_loop_of_the_estimated_slip(formulation):
    """The coefficients read off numerically give, at any (S, Y_j, mu), the LMIs written with
    ``Acl``, ``w`` and ``K`` of :func:`robust.closed_loop` (the independent model)."""
    spec = _robust_spec(0.02, "sample_time=0.05")
    rng = np.random.default_rng(0)
    D = np.asarray(spec.error_max) if formulation == "delta" else np.ones(3)
    eta = spec.eta_bar
    E = np.array([eta, eta / spec.wheel_base]) if formulation == "delta" else np.ones(2)
    data = _robust_data(spec, 2, formulation, D, E, 16)
    S_hat, Y_hat, mu = _a_point(data.decrease.shape[2], rng)
    x = np.concatenate([S_hat.ravel(order="F"), *(y.ravel(order="F") for y in Y_hat), [mu]])
    S = D[:, None] * S_hat * D[None, :]
    Y = E[None, :, None] * Y_hat * D[None, None, :]
    theta = rb.slip_cover(spec.slip_bounds, 0.02, 2).vertices(spec.v_ref_bounds)
    Acl, w, K = rb.closed_loop(spec, Y @ np.linalg.inv(S), theta)
    T, kappa = spec.sample_time, 0.97
    for k in (0, 17, 200, len(theta) - 1):
        La = (data.decrease[k] @ x).reshape(11, 11, order="F")
        Lb = (data.invariance[k] @ x + data.offset[k]).reshape(7, 7, order="F")
        AS, KS = Acl[k] @ S, K[k] @ S  # K(gamma_hat) S = Y(gamma_hat)
        if formulation == "shift":
            rate, corner = kappa, 1 - kappa - INVARIANCE_MARGIN
            Qh, Rh = matrix_sqrt(spec.Q), matrix_sqrt(spec.R)
            want_a = np.block(
                [
                    [S, AS.T, (Qh @ S).T, (Rh @ KS).T],
                    [AS, S, np.zeros((3, 5))],
                    [Qh @ S, np.zeros((3, 3)), mu * np.eye(3), np.zeros((3, 2))],
                    [Rh @ KS, np.zeros((2, 6)), mu * np.eye(2)],
                ]
            )
            Lb = Lb + rate * (data.rate @ x).reshape(7, 7, order="F") + corner * data.corner
            want_b = np.block(
                [
                    [kappa * S, np.zeros((3, 1)), AS.T],
                    [np.zeros((1, 3)), np.full((1, 1), corner), w[k][None]],
                    [AS, w[k][:, None], S],
                ]
            )
            assert_allclose(La, want_a, rtol=1e-12, atol=1e-12)
            assert_allclose(Lb, want_b, rtol=1e-12, atol=1e-12)
        else:  # W = (Acl S - S) / T and w / T, in the scaled coordinates
            Di = 1.0 / D
            W = Di[:, None] * (AS - S) / T * Di[None, :]
            assert_allclose(La[:3, :3], -(W + W.T), rtol=1e-9, atol=1e-9)
            assert_allclose(La[3:6, :3], W, rtol=1e-9, atol=1e-9)
            assert_allclose(La[9:, :3], matrix_sqrt(spec.R / T) @ (KS * Di[None, :]), atol=1e-9)
            assert_allclose(Lb[4:, 3], Di * w[k] / T, rtol=1e-12, atol=1e-12)
            assert_allclose(Lb[:3, 3], -Di * w[k] / T, rtol=1e-12, atol=1e-12)
            assert_allclose(Lb[4:, 4:], S_hat / T, rtol=1e-12)


def test_a_robust_problem_refuses_an_exact_slip_spec_and_back(paper_spec):
    with pytest.raises(ValueError, match="slip cover"):
        Problem40(cover_splits=1).assign(paper_spec)
    with pytest.raises(ValueError, match="slip cover"):
        Problem40().assign(_robust_spec(0.01))
