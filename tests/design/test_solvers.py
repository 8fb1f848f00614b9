"""The one solver table: cvxpy's names, a ladder for each solver and none for another, and the
config's ``design.solver`` naming the same solvers."""

from __future__ import annotations

import typing

import cvxpy as cp
import pytest

from slipbench.config.schema import Design
from slipbench.design.formulation import Problem40
from slipbench.design.ladder import LADDERS
from slipbench.design.solvers import SOLVERS
from slipbench.errors import SolverFailed


def test_the_table_holds_cvxpys_names_of_the_solvers():
    assert SOLVERS == {"clarabel": cp.CLARABEL, "cvxopt": cp.CVXOPT, "scs": cp.SCS}


def test_every_solver_has_a_ladder_whose_rungs_use_solvers_of_the_table():
    assert set(LADDERS) == set(SOLVERS)
    assert {a.solver for rungs in LADDERS.values() for a in rungs} <= set(SOLVERS)


def test_the_config_names_the_solvers_of_the_table():
    field = Design.model_fields["solver"]
    assert typing.get_args(field.annotation) == tuple(SOLVERS)


def test_a_solver_not_in_the_table_is_refused_before_any_solve(paper_spec):
    with pytest.raises(SolverFailed, match=r"unknown solver 'mosek'; expected one of \['clarabel'"):
        Problem40().solve(paper_spec, "mosek")
