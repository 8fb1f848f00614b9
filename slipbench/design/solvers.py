"""The conic solvers problem (40) can be handed to, and the settings each accepts.

:data:`SOLVERS` is the one table of the solvers: their names in the config and cvxpy's;
:meth:`slipbench.design.formulation.Problem40.solve` hands cvxpy the name it finds there, and
the settings ladder (:data:`slipbench.design.ladder.LADDERS`) has a ladder for each of them and
no other (``tests/design/test_solvers.py`` checks that, and the config's ``design.solver``).

Settings are checked by name and type before any solve, so a typo in
``design.solver_options`` is a config error naming the key, not a solver crash.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = [
    "CVXOPT_KKT_SOLVERS",
    "CVXOPT_OPTIONS",
    "SCS_OPTIONS",
    "SOLVERS",
    "check_options",
    "solver_settings",
]

#: The solvers, by their name in the config (``design.solver``) -> cvxpy's name of the solver
#: (the strings ``cvxpy.CLARABEL``, ``cvxpy.CVXOPT`` and ``cvxpy.SCS``, written out so that
#: checking a config imports no cvxpy).
SOLVERS: dict[str, str] = {"clarabel": "CLARABEL", "cvxopt": "CVXOPT", "scs": "SCS"}

#: The KKT solvers CVXOPT's ``conelp`` takes through cvxpy: its own ``chol`` (the default),
#: ``chol2``, ``ldl``, ``ldl2`` and ``qr``, and cvxpy's ``robust`` (an LDL factorisation).
CVXOPT_KKT_SOLVERS = ("chol", "chol2", "ldl", "ldl2", "qr", "robust")

#: CVXOPT settings as cvxpy passes them (name -> type), from cvxpy's solver-options
#: documentation: ``max_iters`` (renamed ``maxiters`` for CVXOPT, default 100), ``abstol``
#: (1e-7), ``reltol`` (1e-6), ``feastol`` (1e-7), ``refinement`` (iterative-refinement steps,
#: 1), ``kktsolver`` (one of :data:`CVXOPT_KKT_SOLVERS`), and cvxpy's ``verbose``.
CVXOPT_OPTIONS: dict[str, type] = {
    "max_iters": int,
    "abstol": float,
    "reltol": float,
    "feastol": float,
    "refinement": int,
    "kktsolver": str,
    "verbose": bool,
}

#: Settings that take one of a few strings: (solver, name) -> the allowed values.
_CHOICES: dict[tuple[str, str], tuple[str, ...]] = {("cvxopt", "kktsolver"): CVXOPT_KKT_SOLVERS}

#: SCS 3 settings (name -> type), from its documentation.
SCS_OPTIONS: dict[str, type] = {
    "max_iters": int,
    "eps_abs": float,
    "eps_rel": float,
    "eps_infeas": float,
    "alpha": float,
    "scale": float,
    "adaptive_scale": bool,
    "normalize": bool,
    "rho_x": float,
    "acceleration_lookback": int,
    "acceleration_interval": int,
    "time_limit_secs": float,
    "verbose": bool,
}


def solver_settings(solver: str) -> dict[str, type]:
    """Name -> type of every setting ``solver`` accepts."""
    if solver == "scs":
        return dict(SCS_OPTIONS)
    if solver == "cvxopt":
        return dict(CVXOPT_OPTIONS)
    import clarabel

    defaults = clarabel.DefaultSettings()
    return {
        k: type(getattr(defaults, k))
        for k in dir(defaults)
        if not k.startswith("_")
        and not callable(getattr(defaults, k))
        and isinstance(getattr(defaults, k), bool | int | float | str)
    }


#: Float settings that may be +inf: "no limit" (Clarabel's default time_limit is inf).
_UNLIMITED = {("clarabel", "time_limit"), ("scs", "time_limit_secs")}
#: Int settings that may be negative (SCS: a negative lookback selects type-I acceleration).
_SIGNED = {("scs", "acceleration_lookback")}


def _out_of_range(solver: str, key: str, value: Any) -> str | None:
    """What a number must be when ``value`` is not that, else None: every float setting of
    these solvers (tolerances, scalings, step fractions, time limits) is finite and >= 0 (NaN
    and inf reached the solver and ended in a status no rung could fix), every int setting
    (iterations, threads) >= 0, with the exceptions :data:`_UNLIMITED` and :data:`_SIGNED`."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    if isinstance(value, float):
        unlimited = (solver, key) in _UNLIMITED
        if math.isnan(value) or value < 0 or (math.isinf(value) and not unlimited):
            return "a float >= 0 (or inf, no limit)" if unlimited else "a finite float >= 0"
        return None
    if value < 0 and (solver, key) not in _SIGNED:
        return "an int >= 0"
    return None


def check_options(solver: str, options: dict[str, Any]) -> dict[str, Any]:
    """``options`` with ints promoted where the setting is a float.

    Raises
    ------
    ValueError
        ``"@<key>: <what is wrong>"`` for the first unknown setting (with the closest known
        names), the first value of the wrong type, out of range (a float NaN, infinite or
        negative, an int negative: ``_out_of_range``) or not among a setting's choices
        (CVXOPT's ``kktsolver``); the leading ``@`` tells the config's
        error formatter to name ``<key>`` under ``design.solver_options``.
    """
    import difflib

    known = solver_settings(solver)
    out = {}
    for key, value in options.items():
        want = known.get(key)
        if want is None:
            close = difflib.get_close_matches(key, known, n=3) or sorted(known)[:6]
            msg = f"@{key}: unknown {solver} setting (did you mean {', '.join(close)}?)"
            raise ValueError(msg)
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, want) or (want is not bool and isinstance(value, bool)):
            article = "an" if want is int else "a"
            msg = f"@{key}: expected {article} {want.__name__} for {solver}; found {value!r}"
            raise ValueError(msg)
        if (why := _out_of_range(solver, key, value)) is not None:
            msg = f"@{key}: expected {why} for {solver}; found {value!r}"
            raise ValueError(msg)
        choices = _CHOICES.get((solver, key))
        if choices is not None and value not in choices:
            msg = f"@{key}: expected one of {', '.join(choices)} for {solver}; found {value!r}"
            raise ValueError(msg)
        out[key] = value
    return out
