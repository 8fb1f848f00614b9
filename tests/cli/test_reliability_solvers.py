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
