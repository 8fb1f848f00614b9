"""The settings ladder: the documented list of attempts per solver, and the user's settings
merged into every rung."""

from __future__ import annotations

import pytest

from slipbench.design.ladder import ladder
from slipbench.errors import SolverFailed

#: The attempts synth made before the ladder became data (one per line of ``attempts``).
PAPER_LADDER = [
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
CVXOPT_TAIL = ["delta form, cvxopt kktsolver=qr", "delta form, cvxopt kktsolver=robust"]


def test_the_ladder_is_the_documented_list_of_attempts(paper_spec):
    from dataclasses import replace

    assert [a.describe() for a in ladder(paper_spec, "clarabel")] == PAPER_LADDER + CVXOPT_TAIL
    shift = replace(paper_spec, formulation="shift")
    assert [a.describe() for a in ladder(shift, "clarabel")] == [
        line.replace("delta form", "shift form") for line in PAPER_LADDER[:-1] + CVXOPT_TAIL
    ]
    assert [a.describe() for a in ladder(paper_spec, "cvxopt")] == [
        CVXOPT_TAIL[0],
        "delta form, cvxopt defaults",
        CVXOPT_TAIL[1],
        *PAPER_LADDER,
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
