"""Problem (40) solved and certified: the paper's optimum and the status policy (a proof of
infeasibility naming its constraint groups, the ladder's order on crashes and on answers that
fail the certificate)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slipbench.config import load_config
from slipbench.design.formulation import Problem40, SolveOutcome
from slipbench.design.ladder import ladder
from slipbench.design.spec import DesignSpec
from slipbench.design.synthesis import synthesize
from slipbench.errors import DesignInfeasible, SolverFailed

from ..conftest import PAPER_YAML
from .test_ladder import CVXOPT_TAIL, PAPER_LADDER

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


def test_an_infeasible_delta_design_is_proved_infeasible_in_the_shift_form():
    cfg = load_config(PAPER_YAML, ["design.slip.1=0.35"])
    with pytest.raises(DesignInfeasible) as info:
        synthesize(DesignSpec.from_config(cfg))
    assert info.value.groups == ("input", "performance")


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
    expected = [PAPER_LADDER[0] + ": crashed", PAPER_LADDER[-1] + ": optimal_inaccurate"]
    expected += [line + ": crashed" for line in PAPER_LADDER[1:-1] + CVXOPT_TAIL]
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
    assert r.attempts[3].startswith(PAPER_LADDER[0] + ": ")
    assert r.attempts[-1] in [rung + ": optimal" for rung in PAPER_LADDER]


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
