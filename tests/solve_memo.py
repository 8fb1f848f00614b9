"""One solve per distinct design per pytest run.

Many tests run a command in a fresh directory, with no artefact, so each solved the paper design
again: the same LMI problem (40) was solved and the same slip analysis bisected dozens of times in
one run.  Solves and analyses are deterministic on one machine, so the test session keeps the
answer of each distinct call of :func:`slipbench.design.synthesis.synthesize` and
:func:`slipbench.design.robust.slip_error_bounds` (keyed by a hash of every argument, and of the
settings ladder) and hands out copies.  A test that replaces the solver (``Problem40.solve``,
``cvxpy.Problem.solve``) to inject a fault bypasses the memo, as does a call with a compiled
``problem`` to reuse.  Subprocesses solve for themselves.

``SLIPBENCH_TEST_MEMO=0`` turns it off (every call solves, as the product does).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import os
import pickle

import cvxpy as cp

from slipbench.design import formulation, ladder, robust, synthesis
from slipbench.errors import DesignError

__all__ = ["MEMO", "install"]


class Memo:
    """Answers of expensive pure calls, by a hash of their arguments."""

    def __init__(self) -> None:
        #: off for a test that counts what one real solve does (fixture ``no_solve_memo``)
        self.enabled = True
        self.entries: dict[str, tuple[bool, object]] = {}
        self.hits: dict[str, int] = {}
        self.misses: dict[str, int] = {}

    def wrap(self, fn, *, context, pristine):
        name = fn.__name__

        @functools.wraps(fn)
        def memoised(*args, **kwargs):
            if not self.enabled or not pristine(kwargs):
                return fn(*args, **kwargs)
            try:
                key = hashlib.sha256(
                    pickle.dumps((name, context(), args, sorted(kwargs.items())), protocol=5)
                ).hexdigest()
            except (pickle.PicklingError, TypeError, AttributeError):
                return fn(*args, **kwargs)
            if key in self.entries:
                self.hits[name] = self.hits.get(name, 0) + 1
                ok, value = self.entries[key]
                if ok:
                    return copy.deepcopy(value)
                raise copy.copy(value)
            self.misses[name] = self.misses.get(name, 0) + 1
            try:
                value = fn(*args, **kwargs)
            except DesignError as exc:  # an answer too (e.g. infeasible); not an interrupt
                self.entries[key] = (False, copy.copy(exc))
                raise
            self.entries[key] = (True, copy.deepcopy(value))
            return value

        memoised.__wrapped_by_memo__ = True
        return memoised

    def summary(self) -> str:
        names = sorted(set(self.hits) | set(self.misses))
        return ", ".join(
            f"{n}: {self.misses.get(n, 0)} computed, {self.hits.get(n, 0)} reused" for n in names
        )


MEMO = Memo()
_P40_SOLVE = formulation.Problem40.solve
_CP_SOLVE = cp.Problem.solve


def _solver_untouched(kwargs) -> bool:
    return (
        kwargs.get("problem") is None
        and formulation.Problem40.solve is _P40_SOLVE
        and cp.Problem.solve is _CP_SOLVE
    )


def install() -> bool:
    """Put the memo in front of the two functions (once); False when turned off."""
    if os.environ.get("SLIPBENCH_TEST_MEMO", "1") == "0":
        return False
    if not getattr(synthesis.synthesize, "__wrapped_by_memo__", False):
        synthesis.synthesize = MEMO.wrap(
            synthesis.synthesize,
            context=lambda: repr(ladder.LADDERS),
            pristine=_solver_untouched,
        )
    if not getattr(robust.slip_error_bounds, "__wrapped_by_memo__", False):
        robust.slip_error_bounds = MEMO.wrap(
            robust.slip_error_bounds,
            context=lambda: (robust.DELTA_RTOL,),
            pristine=lambda kwargs: True,
        )
    return True
