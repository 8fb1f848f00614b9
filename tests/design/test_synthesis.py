"""Problem (40): the paper's optimum, independent checks of the LMIs, and the status policy."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slipbench.config import load_config
from slipbench.design.spec import DesignSpec, matrix_sqrt
from slipbench.design.synthesis import Problem40, SolveOutcome, ladder, synthesize
from slipbench.errors import DesignInfeasible, SolverFailed

from ..conftest import PAPER_YAML

#: mu of the paper config from an independent solve (the issue's reference value).
MU_REFERENCE = 147.673


def test_paper_design_is_optimal_and_matches_the_reference_mu(paper_result):
    r = paper_result
    assert r.status == "optimal"
    assert r.mu == pytest.approx(MU_REFERENCE, rel=1e-3)
    assert r.certificate.passed, r.certificate.failures
    assert r.gains.shape == (16, 2, 3)
    assert_allclose(r.P @ r.S, np.eye(3), atol=1e-9)


def test_every_vertex_closed_loop_is_schur_stable(paper_result):
    r, spec = paper_result, paper_result.spec
    for gamma, K in zip(r.vertices, r.gains, strict=True):
        rho = np.abs(np.linalg.eigvals(spec.A(gamma) + spec.B @ K)).max()
        assert rho < 1.0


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


def test_jacobian_model_is_certified_too():
    cfg = load_config(PAPER_YAML, ["design.model=jacobian"])
    r = synthesize(DesignSpec.from_config(cfg))
    assert r.status == "optimal"
    assert r.certificate.passed, r.certificate.failures


#: mu of the braking range design.slip = [-0.1, 0.2] on the paper robot (measured, clarabel).
MU_BRAKING = 132.575


def test_a_range_with_braking_certifies_and_its_gains_slow_a_braking_wheel():
    """Negative slip (the ground faster than the rim) is a design like any other: problem (40)
    over [-0.1, 0.2] is solved and certified, and an independent, denser certificate of the
    same answer (10x the interior points, another seed) passes too."""
    from slipbench.closedloop.controllers.adaptive import Adaptive
    from slipbench.design.certificate import certify

    spec = DesignSpec.from_config(load_config(PAPER_YAML, ["design.slip=[-0.1, 0.2]"]))
    r = synthesize(spec)
    assert r.status == "optimal"
    assert r.mu == pytest.approx(MU_BRAKING, rel=1e-3)
    assert r.certificate.passed, r.certificate.failures
    dense = certify(spec, r.P, r.mu, r.gains, interior_samples=20_000, seed=7)
    assert dense.passed, dense.failures
    assert dense.input_margin_min > 0.05  # m/s: v^M is not reached anywhere on E(P) x Gamma
    # at e = 0 the law sends v_ref / (1 - i): slower than the reference on a braking wheel
    law = Adaptive(r.gains, r.vertices, 0.5)
    cmd = law(np.zeros((1, 3)), np.array([1.0, 1.0]), np.array([[-0.1, 0.0]]))
    assert_allclose(cmd.wheels, [[1.0 / 1.1, 1.0]], rtol=1e-12)


@pytest.mark.fault
def test_infeasible_design_names_the_constraint_group():
    cfg = load_config(PAPER_YAML, ["design.performance_box=[0.9, 0.9, 0.5]"])
    with pytest.raises(DesignInfeasible) as info:
        synthesize(DesignSpec.from_config(cfg))
    assert info.value.groups == ("performance",)
    assert "it becomes feasible with the performance region Psi (39) shrunk 10x" in str(info.value)


def test_an_input_limited_design_names_the_input_group():
    cfg = load_config(PAPER_YAML, ["design.slip.1=0.35"])  # eta_bar = 0.19 m/s > 0: not refused
    with pytest.raises(DesignInfeasible) as info:
        synthesize(DesignSpec.from_config(cfg))
    assert info.value.groups == ("input", "performance")
    assert "without the input constraints (35)" in str(info.value)


@pytest.mark.fault
def test_an_inaccurate_infeasibility_is_not_taken_as_proof(paper_spec, monkeypatch):
    def inaccurate(self, spec, solver="clarabel", **options):
        return SolveOutcome("infeasible_inaccurate", None, None, None, 0.0, 0.0)

    monkeypatch.setattr(Problem40, "solve", inaccurate)
    with pytest.raises(SolverFailed) as info:
        synthesize(paper_spec)
    assert info.value.status == "infeasible_inaccurate"
    assert "not a proof" in str(info.value)


@pytest.mark.fault
def test_optimal_inaccurate_is_refused(paper_spec):
    with pytest.raises(SolverFailed) as info:
        synthesize(paper_spec, "scs", solver_options={"max_iters": 5})
    assert info.value.status == "optimal_inaccurate"
    assert "only 'optimal' is accepted" in str(info.value)


@pytest.mark.fault
def test_solver_exception_becomes_solver_failed(paper_spec):
    with pytest.raises(SolverFailed, match="failed on problem"):
        # every rung of SCS's ladder gets it (a config refuses it: test_reliability_solvers.py)
        synthesize(paper_spec, "scs", solver_options={"max_iters": -1})


@pytest.mark.fault
def test_solver_error_is_wrapped(paper_spec, monkeypatch):
    import cvxpy as cp

    def boom(self, *args, **kwargs):
        raise cp.error.SolverError("numerical trouble")

    monkeypatch.setattr(cp.Problem, "solve", boom)
    with pytest.raises(SolverFailed, match="SolverError: numerical trouble"):
        synthesize(paper_spec)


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
    from slipbench.design import synthesis

    monkeypatch.setitem(synthesis.LADDERS, "clarabel", synthesis._CLARABEL_RUNGS)
    cfg = load_config(PAPER_YAML, {"sample_time": 0.02, "design.formulation": "shift"})
    r = synthesize(DesignSpec.from_config(cfg))
    assert not r.certificate.passed
    assert "Lyapunov inequality (21) violated" in r.certificate.failures[0]


@pytest.mark.slow
def test_the_shift_form_at_20_ms_certifies_on_the_cvxopt_rung():
    cfg = load_config(PAPER_YAML, {"sample_time": 0.02, "design.formulation": "shift"})
    r = synthesize(DesignSpec.from_config(cfg))
    assert r.certificate.passed, r.certificate.failures
    assert r.attempts[-2] == "shift form, clarabel defaults: optimal but fails the certificate"
    assert r.attempts[-1] == "shift form, cvxopt kktsolver=qr: optimal"
    assert r.mu == pytest.approx(121.5727, rel=1e-5)  # the delta form's mu (guide table)


def test_given_solver_options_are_merged_into_every_rung_and_recorded(paper_spec, paper_result):
    # issue 36: given options replaced the whole ladder, so {verbose: true} ended uncertified
    opts = {"max_iter": 400, "tol_gap_rel": 1e-9}
    r = synthesize(paper_spec, solver_options=opts)
    assert r.certificate.passed
    # the rung that certifies follows the CPU's BLAS kernels (the first ends optimal_inaccurate
    # under OPENBLAS_CORETYPE=Nehalem): whichever it is, it is a rung with the user's keys won
    assert r.solver_options in [a.options for a in ladder(paper_spec, "clarabel", opts)]
    assert opts.items() <= r.solver_options.items()
    assert r.attempts[0].startswith("delta form, clarabel tol_gap_abs=1e-10, tol_gap_rel=1e-09")
    assert r.mu == pytest.approx(paper_result.mu, rel=1e-6)


def test_the_ladder_with_options_is_the_ladder_with_the_users_keys_winning(paper_spec):
    plain = ladder(paper_spec, "clarabel")
    given = {"verbose": True, "tol_feas": 1e-9}
    merged = ladder(paper_spec, "clarabel", given)
    assert [(a.formulation, a.solver, a.after_crash) for a in merged] == [
        (a.formulation, a.solver, a.after_crash) for a in plain
    ]
    for a, b in zip(plain, merged, strict=True):
        if b.solver == "clarabel":
            assert b.options == {**a.options, **given}
        else:  # CVXOPT's rungs take the settings CVXOPT has: verbose, not tol_feas
            assert b.options == {**a.options, "verbose": True}
    # a rung the merge makes equal to an earlier one is not tried twice: with rung 1's
    # tolerances given, rungs 4, 5, 6 (refinement, equilibration, defaults) become 3, 2, 1
    tight = ladder(paper_spec, "clarabel", dict(plain[0].options))
    assert len(tight) == len(plain) - 3
    assert len({(a.formulation, a.solver, tuple(a.options.items())) for a in tight}) == len(tight)
    assert ladder(paper_spec, "clarabel", {}) == plain


def test_an_infeasible_delta_design_is_proved_infeasible_in_the_shift_form():
    cfg = load_config(PAPER_YAML, ["design.slip.1=0.35"])
    with pytest.raises(DesignInfeasible) as info:
        synthesize(DesignSpec.from_config(cfg))
    assert info.value.groups == ("input", "performance")


#: The attempts synth made before the ladder became data (one per line of ``attempts``).
_PAPER_LADDER = [
    "delta form, clarabel tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10",
    "delta form, clarabel tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, "
    "equilibrate_max_iter=50",
    "delta form, clarabel tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, "
    "iterative_refinement_reltol=1e-14, iterative_refinement_abstol=1e-14, "
    "iterative_refinement_max_iter=50",
    "delta form, clarabel iterative_refinement_reltol=1e-14, iterative_refinement_abstol=1e-14, "
    "iterative_refinement_max_iter=50",
    "delta form, clarabel equilibrate_max_iter=50",
    "delta form, clarabel defaults",
    "shift form, clarabel defaults",
]
#: The rungs of the other interior-point solver that follow (issue 19).
_CVXOPT_TAIL = ["delta form, cvxopt kktsolver=qr", "delta form, cvxopt kktsolver=robust"]


def test_the_ladder_is_the_documented_list_of_attempts(paper_spec):
    from dataclasses import replace

    from slipbench.design.synthesis import ladder

    assert [a.describe() for a in ladder(paper_spec, "clarabel")] == _PAPER_LADDER + _CVXOPT_TAIL
    shift = replace(paper_spec, formulation="shift")
    assert [a.describe() for a in ladder(shift, "clarabel")] == [
        line.replace("delta form", "shift form") for line in _PAPER_LADDER[:-1] + _CVXOPT_TAIL
    ]
    assert [a.describe() for a in ladder(paper_spec, "cvxopt")] == [
        _CVXOPT_TAIL[0],
        "delta form, cvxopt defaults",
        _CVXOPT_TAIL[1],
        *_PAPER_LADDER,
    ]
    assert [a.describe() for a in ladder(paper_spec, "scs")] == [
        "delta form, scs defaults",
        "shift form, scs defaults",
    ]
    given = ladder(paper_spec, "scs", {"max_iters": 5})
    assert [a.describe() for a in given] == [  # merged into each rung (issue 36)
        "delta form, scs max_iters=5",
        "shift form, scs max_iters=5",
    ]
    with pytest.raises(SolverFailed, match="unknown solver"):
        ladder(paper_spec, "nope")


@pytest.mark.fault
def test_a_crash_in_the_delta_form_asks_the_shift_form_next_and_all_is_recorded(
    paper_spec, monkeypatch
):
    """Every attempt is made once, in the ladder's order except that the shift form comes
    right after the first delta crash; the error lists them all."""
    solve = Problem40.solve
    seen = []

    def delta_crashes(self, spec, solver="clarabel", **options):
        seen.append(self.formulation)
        if self.formulation == "delta":
            raise SolverFailed("solver clarabel failed on problem (40): boom")
        return SolveOutcome("optimal_inaccurate", 1.0, None, None, 0.0, 0.0)

    monkeypatch.setattr(Problem40, "solve", delta_crashes)
    with pytest.raises(SolverFailed) as info:
        synthesize(paper_spec)
    assert seen == ["delta", "shift"] + ["delta"] * 7
    expected = [_PAPER_LADDER[0] + ": crashed", _PAPER_LADDER[-1] + ": optimal_inaccurate"]
    expected += [line + ": crashed" for line in _PAPER_LADDER[1:-1] + _CVXOPT_TAIL]
    assert list(info.value.tried) == expected
    assert "boom (tried " in str(info.value)
    monkeypatch.setattr(Problem40, "solve", solve)


@pytest.mark.fault
def test_when_every_clarabel_rung_fails_cvxopt_is_asked_and_the_certificate_decides(
    paper_spec, monkeypatch
):
    """Clarabel crashes or is inaccurate on every rung: the next solver is CVXOPT, with its own
    settings; its answer is returned only because it certifies, and every attempt is recorded
    with its solver."""
    solve = Problem40.solve
    solvers = []

    def clarabel_fails(self, spec, solver="clarabel", **options):
        solvers.append(solver)
        if solver == "clarabel":
            return SolveOutcome("optimal_inaccurate", 1.0, None, None, 0.0, 0.0)
        return solve(self, spec, solver, **options)

    monkeypatch.setattr(Problem40, "solve", clarabel_fails)
    r = synthesize(paper_spec)
    assert solvers == ["clarabel"] * 7 + ["cvxopt"]
    assert r.solver == "cvxopt"
    assert r.solver_options == {"kktsolver": "qr"}
    assert r.certificate.passed
    assert r.mu == pytest.approx(147.674, rel=1e-5)
    assert [a.split(",")[1].split()[0] for a in r.attempts] == solvers
    assert r.attempts[-1] == "delta form, cvxopt kktsolver=qr: optimal"


@pytest.mark.fault
def test_an_uncertified_cvxopt_answer_moves_on_to_the_next_rung(paper_spec, monkeypatch):
    """An optimal status is not enough: an answer that fails the certificate is recorded as such
    and the ladder goes on (here from CVXOPT's first rung to Clarabel's)."""
    solve = Problem40.solve

    def cvxopt_wrong(self, spec, solver="clarabel", **options):
        if solver == "cvxopt":  # "optimal", but S = I, K = 0 prove nothing
            return SolveOutcome("optimal", 1.0, np.eye(3), np.zeros((16, 2, 3)), 0.0, 0.0)
        return solve(self, spec, solver, **options)

    monkeypatch.setattr(Problem40, "solve", cvxopt_wrong)
    r = synthesize(paper_spec, "cvxopt")
    assert r.certificate.passed
    assert r.solver == "clarabel"
    assert r.mu == pytest.approx(147.674, rel=1e-5)
    assert all(a.endswith("optimal but fails the certificate") for a in r.attempts[:3])
    # then Clarabel's ladder from its first rung, to the first certified answer (which rung
    # that is follows the CPU's BLAS kernels: the first ends optimal_inaccurate on some)
    assert r.attempts[3].startswith(_PAPER_LADDER[0] + ": ")
    assert r.attempts[-1] in [rung + ": optimal" for rung in _PAPER_LADDER]


#: The two robots of issue 19 that Clarabel alone could not certify (a freshly built problem,
#: the default ladder): (overrides, attempt that certifies, mu of an independent CVXOPT solve).
_ISSUE_19 = {
    "small-robot": (
        [
            "robot.wheel_base=0.235",
            "robot.max_wheel_speed=0.306",
            "sample_time=0.05",
            "design.wheel_speed_ref=[0.05,0.2]",
        ],
        "delta form, cvxopt kktsolver=qr: optimal",
        283.4,
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(_ISSUE_19))
def test_the_issue_19_robots_certify_on_the_cvxopt_rung(case):
    sets, rung, mu = _ISSUE_19[case]
    r = synthesize(DesignSpec.from_config(load_config(PAPER_YAML, sets)))
    assert r.certificate.passed, r.certificate.failures
    assert r.attempts[-1] == rung
    assert r.mu == pytest.approx(mu, rel=1e-3)


def test_cvxopt_alone_certifies_the_paper_design(paper_spec, paper_result):
    r = synthesize(paper_spec, "cvxopt")
    assert r.certificate.passed
    assert r.solver == "cvxopt"
    assert r.attempts == ("delta form, cvxopt kktsolver=qr: optimal",)
    assert r.mu == pytest.approx(paper_result.mu, rel=1e-6)
