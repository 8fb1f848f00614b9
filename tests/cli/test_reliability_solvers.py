"""Bad solver inputs over the CLI (issue 19): an unknown solver, settings of another solver, a
CVXOPT setting of the wrong type or value.  Each is one line on stderr, exit 2, no traceback and
no file created or changed (the checks of ``test_reliability.py``, reused)."""

from __future__ import annotations

import pytest

from .test_reliability import _check, good_artifact, workdir  # noqa: F401 (fixtures)

#: (id, --set items, needle in stderr)
SOLVER_CASES = [
    (
        "unknown-solver",
        ["design.solver=mosek"],
        "design.solver: expected 'clarabel', 'cvxopt' or 'scs'; found 'mosek'",
    ),
    (
        "unknown-solver-with-options",
        ["design.solver=mosek", "design.solver_options={max_iters: 5}"],
        "design.solver: expected 'clarabel', 'cvxopt' or 'scs'; found 'mosek'",
    ),
    (
        "clarabel-option-for-cvxopt",
        ["design.solver=cvxopt", "design.solver_options={max_iter: 5}"],
        "design.solver_options.max_iter: unknown cvxopt setting (did you mean max_iters?)",
    ),
    (
        "cvxopt-option-for-clarabel",
        ["design.solver_options={kktsolver: qr}"],
        "design.solver_options.kktsolver: unknown clarabel setting",
    ),
    (
        "cvxopt-option-for-scs",
        ["design.solver=scs", "design.solver_options={abstol: 1.0e-8}"],
        "design.solver_options.abstol: unknown scs setting",
    ),
    (
        "scs-option-for-cvxopt",
        ["design.solver=cvxopt", "design.solver_options={eps_abs: 1.0e-8}"],
        "design.solver_options.eps_abs: unknown cvxopt setting",
    ),
    (
        "cvxopt-option-wrong-type",
        ["design.solver=cvxopt", "design.solver_options={abstol: tight}"],
        "design.solver_options.abstol: expected a float for cvxopt; found 'tight'",
    ),
    (
        "cvxopt-iterations-not-an-int",
        ["design.solver=cvxopt", "design.solver_options={max_iters: 2.5}"],
        "design.solver_options.max_iters: expected an int for cvxopt; found 2.5",
    ),
    (
        "cvxopt-unknown-kkt-solver",
        ["design.solver=cvxopt", "design.solver_options={kktsolver: lu}"],
        "design.solver_options.kktsolver: expected one of chol, chol2, ldl, ldl2, qr, robust for "
        "cvxopt; found 'lu'",
    ),
    # issue 36: NaN, inf and negative numbers reached the solver (exit 3, not 2)
    (
        "clarabel-tolerance-nan",
        ["design.solver_options={tol_feas: .nan}"],
        "design.solver_options.tol_feas: expected a finite float >= 0 for clarabel; found nan",
    ),
    (
        "clarabel-tolerance-inf",
        ["design.solver_options={tol_gap_rel: .inf}"],
        "design.solver_options.tol_gap_rel: expected a finite float >= 0 for clarabel; found inf",
    ),
    (
        "clarabel-tolerance-negative",
        ["design.solver_options={tol_feas: -1.0e-8}"],
        "design.solver_options.tol_feas: expected a finite float >= 0 for clarabel; found -1e-08",
    ),
    (
        "clarabel-iterations-negative",
        ["design.solver_options={max_iter: -1}"],
        "design.solver_options.max_iter: expected an int >= 0 for clarabel; found -1",
    ),
    (
        "clarabel-time-limit-nan",
        ["design.solver_options={time_limit: .nan}"],
        "design.solver_options.time_limit: expected a float >= 0 (or inf, no limit) for clarabel",
    ),
    (
        "cvxopt-tolerance-nan",
        ["design.solver=cvxopt", "design.solver_options={abstol: .nan}"],
        "design.solver_options.abstol: expected a finite float >= 0 for cvxopt; found nan",
    ),
    (
        "scs-tolerance-minus-inf",
        ["design.solver=scs", "design.solver_options={eps_abs: -.inf}"],
        "design.solver_options.eps_abs: expected a finite float >= 0 for scs; found -inf",
    ),
    (
        "tolerance-text",
        ["design.solver_options={tol_feas: tight}"],
        "design.solver_options.tol_feas: expected a float for clarabel; found 'tight'",
    ),
]


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("sets", "needle"), [c[1:] for c in SOLVER_CASES], ids=[c[0] for c in SOLVER_CASES]
)
@pytest.mark.parametrize("json_out", [False, True], ids=["text", "json"])
def test_a_bad_solver_input_is_one_line_exit_2_and_writes_nothing(
    workdir,  # noqa: F811
    capsys,
    sets,
    needle,
    json_out,
):
    argv = ["synth", "paper.yaml", "--out", "artifacts/x.h5", *(["--json"] if json_out else [])]
    for item in sets:
        argv += ["--set", item]
    _check(workdir, capsys, argv, 2, needle)


def test_a_time_limit_may_be_inf_and_options_merge_into_the_ladder():
    from slipbench.design.solvers import check_options

    assert check_options("clarabel", {"time_limit": float("inf")}) == {"time_limit": float("inf")}
    assert check_options("scs", {"acceleration_lookback": -10}) == {"acceleration_lookback": -10}
    assert check_options("clarabel", {"tol_feas": 0}) == {"tol_feas": 0.0}


def test_verbose_alone_keeps_the_ladder_and_the_paper_design_certifies(workdir, capsys):  # noqa: F811
    # issue 36: any solver_options replaced the whole ladder, so {verbose: true} (Clarabel's
    # defaults alone) ended uncertified; merged into each rung, the first rung certifies
    from slipbench.cli import main
    from slipbench.design.gains import CertifiedGains

    argv = ["synth", "paper.yaml", "--out", "v.h5", "--no-advice"]
    assert main([*argv, "--set", "design.solver_options={verbose: true}"]) == 0
    out = capsys.readouterr().out
    assert "certificate: PASSED" in out
    gains = CertifiedGains.read(workdir / "v.h5")
    assert gains.solver_options["verbose"] is True
    assert gains.solver_options["tol_feas"] == 1e-10  # rung 1's tolerances kept
