"""The settings ladder: the attempts :func:`slipbench.design.synthesis.synthesize` makes in turn.

An :class:`Attempt` is one rung: a form of problem (40), a solver of
:data:`slipbench.design.solvers.SOLVERS` and its settings.  :data:`LADDERS` lists the rungs per
configured solver, :func:`ladder` merges ``design.solver_options`` into them, and
:func:`after_crash` reorders what is left when a rung crashed.  Data and rules only: nothing
here solves (the driver is :mod:`slipbench.design.synthesis`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from slipbench.design.solvers import check_options
from slipbench.design.spec import DesignSpec
from slipbench.errors import SolverFailed

__all__ = ["LADDERS", "Attempt", "after_crash", "ladder"]

_TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
_EQUILIBRATE = {"equilibrate_max_iter": 50}
_REFINE = {
    "iterative_refinement_reltol": 1e-14,
    "iterative_refinement_abstol": 1e-14,
    "iterative_refinement_max_iter": 50,
}


@dataclass(frozen=True)
class Attempt:
    """One rung of the settings ladder: a form of problem (40), a solver and its settings.

    Attributes
    ----------
    formulation : {"delta", "shift"} or None
        The form to solve; None: the spec's own (``design.formulation``).  A rung with a form
        of its own is an alternative for specs in another form, skipped when the spec already
        asks for it.
    solver : str
        The conic solver (a key of :data:`slipbench.design.solvers.SOLVERS`).
    options : dict
        Its settings.
    label : str
        Why this rung is on the ladder (documentation; the recorded attempt is the form, the
        solver and the settings, see :meth:`describe`).
    after_crash : bool
        Tried next, before the rungs in between, when a rung in another form crashed.
    """

    formulation: str | None
    solver: str
    options: dict = field(default_factory=dict)
    label: str = ""
    after_crash: bool = False

    def describe(self) -> str:
        """``<form> form, <solver> <settings>`` as recorded in ``attempts``."""
        settings = ", ".join(
            f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in self.options.items()
        )
        return f"{self.formulation} form, {self.solver} {settings or 'defaults'}"


def _shift_fallback(solver: str) -> Attempt:
    return Attempt(
        "shift",
        solver,
        {},
        "last resort of a delta design that gave neither a proof nor a certified answer: the "
        "same feasible set, in which Clarabel finds infeasibility certificates where the delta "
        "form ends in a numerical error (mu grows without bound there); asked first when the "
        "delta form crashes",
        after_crash=True,
    )


#: CVXOPT's KKT solver (:data:`_CVXOPT_QR` first): on problem (40) its default Cholesky KKT
#: solver stops on a singular KKT matrix a few iterations from the optimum (measured: the paper
#: config, the b = 0.43 m robot of the zoo), the QR one does not and certifies them and the small
#: robot where every Clarabel rung crashes; cvxpy's LDL ("robust") is the slowest (~3x).
_CVXOPT_QR = {"kktsolver": "qr"}
_CVXOPT_ROBUST = {"kktsolver": "robust"}

_CLARABEL_RUNGS = (
    Attempt(None, "clarabel", _TIGHT, "tight tolerances"),
    Attempt(None, "clarabel", {**_TIGHT, **_EQUILIBRATE}, "tight, longer equilibration"),
    Attempt(None, "clarabel", {**_TIGHT, **_REFINE}, "tight, finer iterative refinement"),
    Attempt(None, "clarabel", _REFINE, "finer iterative refinement"),
    Attempt(None, "clarabel", _EQUILIBRATE, "longer equilibration"),
    Attempt(None, "clarabel", {}, "Clarabel's defaults"),
    _shift_fallback("clarabel"),
)
_CVXOPT_RUNGS = (
    Attempt(None, "cvxopt", _CVXOPT_QR, "CVXOPT with its QR-based KKT solver"),
    Attempt(None, "cvxopt", {}, "CVXOPT's defaults (Cholesky KKT solver)"),
    Attempt(None, "cvxopt", _CVXOPT_ROBUST, "CVXOPT with cvxpy's LDL KKT solver (slowest)"),
)

#: The attempts tried in turn, per configured solver, until a solve gives a proof of
#: infeasibility or an answer that certifies (``design.solver_options`` are merged into every
#: rung, the user's keys winning: :func:`ladder`).  Clarabel: tight tolerances first (the delta
#: form is conditioned well enough to reach them, and mu is then accurate to ~1e-8); then longer
#: equilibration and tighter iterative refinement, which on the robot configs of
#: ``configs/robots/`` turn Clarabel's ``optimal_inaccurate`` into ``optimal`` (measured: no one
#: setting certifies all of them and the paper config at T_m = 0.002 .. 0.1 s; this ladder does);
#: then Clarabel's defaults; then the shift form.  When all of these crash, are inaccurate or
#: fail the certificate, the other interior-point solver: CVXOPT, QR then LDL KKT solver (its
#: Cholesky default is left out: it stops on a singular KKT matrix where QR does not; ~4 s a
#: solve against Clarabel's ~0.2 s, hence last).  ``cvxopt``: its own three rungs first, then
#: Clarabel's ladder.  ``scs`` (first order, inaccurate on (40)) keeps its own two rungs.
#: The certificate alone decides which answer is returned.
LADDERS: dict[str, tuple[Attempt, ...]] = {
    "clarabel": (*_CLARABEL_RUNGS, _CVXOPT_RUNGS[0], _CVXOPT_RUNGS[2]),
    "cvxopt": (*_CVXOPT_RUNGS, *_CLARABEL_RUNGS),
    "scs": (
        Attempt(None, "scs", {}, "SCS's defaults"),
        _shift_fallback("scs"),
    ),
}


def ladder(spec: DesignSpec, solver: str, solver_options: dict | None = None) -> list[Attempt]:
    """The attempts :func:`~slipbench.design.synthesis.synthesize` makes for ``spec``, in
    order, each in a definite form.

    ``solver_options`` (``design.solver_options``, settings of ``solver``) are merged into every
    rung of the ladder, the user's keys winning over the rung's: ``{verbose: true}`` or a
    larger ``max_iter`` leaves the ladder, and what it certifies, as it is.  A rung of another
    solver (Clarabel's CVXOPT tail, CVXOPT's Clarabel rungs) takes those of the settings it has
    under the same name and type (``verbose``); a rung the merge makes the same as an earlier
    one is not tried twice.

    Raises
    ------
    SolverFailed
        For a solver without a ladder.
    """
    form = spec.formulation
    rungs = LADDERS.get(solver)
    if rungs is None:
        msg = f"unknown solver {solver!r}; expected one of {sorted(LADDERS)}"
        raise SolverFailed(msg)
    given = dict(solver_options or {})
    out: list[Attempt] = []
    for a in rungs:
        if a.formulation == form:
            continue  # an alternative for specs in another form
        options = {**a.options, **_carried(given, solver, a.solver)}
        attempt = dataclasses.replace(a, formulation=a.formulation or form, options=options)
        if all(_key(attempt) != _key(b) for b in out):
            out.append(attempt)
    return out


def _key(a: Attempt) -> tuple:
    return a.formulation, a.solver, tuple(sorted(a.options.items()))


def _carried(options: dict, solver: str, to: str) -> dict:
    """The settings of ``solver`` in ``options`` that a rung of solver ``to`` takes: all of them
    for the same solver, else those ``to`` has under the same name and type."""
    if not options or to == solver:
        return options

    out = {}
    for key, value in options.items():
        try:
            out |= check_options(to, {key: value})
        except ValueError:
            continue
    return out


def after_crash(pending: list[Attempt], crashed: str) -> list[Attempt]:
    """``pending`` with its ``after_crash`` rungs in another form than the one that crashed
    moved to the front: the delta form crashes where mu grows without bound, i.e. mostly on
    infeasible designs, so the shift form is asked for the proof before anything else."""
    first: list[Attempt] = []
    rest: list[Attempt] = []
    for a in pending:
        (first if a.after_crash and a.formulation != crashed else rest).append(a)
    return first + rest
