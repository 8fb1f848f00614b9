"""Problem (40) solved and certified: :func:`synthesize`, with an explicit solver-status policy.

:func:`synthesize` assigns a :class:`~.spec.DesignSpec` to a
:class:`~slipbench.design.formulation.Problem40` (the formulation of (40)), makes the attempts
of the settings ladder (:func:`slipbench.design.ladder.ladder`) in turn, refuses anything but an
``optimal`` status, and certifies the answer with :func:`slipbench.design.certificate.certify`:
the first certified answer is returned as a :class:`SynthesisResult`.  A proof of
infeasibility ends the search, with the constraint groups whose removal makes (40) feasible.

The robust problem (``design.slip_estimate_error > 0``) first searches the S-procedure rate
(:func:`slipbench.design.rate_search.search_rate`), then makes the ladder at the best rate, on
the synthesis covers of :data:`COVER_SPLITS` in turn until the certificate passes.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
from numpy.typing import NDArray

from slipbench.design import robust
from slipbench.design.certificate import Certificate, certify
from slipbench.design.formulation import GROUPS, Problem40, SolveOutcome
from slipbench.design.ladder import Attempt, after_crash, ladder
from slipbench.design.rate_search import search_rate
from slipbench.design.spec import DesignSpec
from slipbench.errors import DesignInfeasible, SolverFailed

__all__ = ["COVER_SPLITS", "PSI_SHRINK", "SynthesisResult", "synthesize"]

#: Cells per wheel of the synthesis covers (64, 256 and 1024 vertices): the next is tried
#: only when the answer on one fails the certificate (the covers are nested, so an answer
#: on a coarser cover holds on a finer one; the finer is less conservative and may land where
#: round-off passes), with the rate search restricted to the golden-section steps around the
#: coarser cover's rate.  A design infeasible on the first cover is not tried on finer ones
#: (measured on the paper config: a solve takes ~1.5 s on 1 cell, ~8 s on 2, ~35 s on 4).
#: The unscheduled design (``fixed``) uses the first cover only.
COVER_SPLITS = (1, 2, 4)


@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """A solved and certified instance of problem (40).

    Attributes
    ----------
    spec : DesignSpec
        The design that was solved.
    mu : float
        Optimal cost bound of (40) (V(e) = mu e'Pe <= mu on Psi).
    S, P : (3, 3) arrays
        ``S = P^-1`` from the solver and ``P``; the invariant ellipsoid is ``e'Pe <= 1``.
    gains : (16, 2, 3) array
        Vertex gains ``K_j = Y_j S^-1``, ``u = K e``.
    Y : (16, 2, 3) array
        The solver's ``Y_j``.
    vertices : (16, 4) array
        Gamma vertices, columns v_r_ref, v_l_ref, i_r, i_l.
    solver, status : str
        Solver name and cvxpy status (always ``optimal`` for a returned result).
    solver_options : dict
        The settings of the solve that gave this result.
    attempts : tuple of str
        Every solve tried, with its settings and status (see
        :data:`~slipbench.design.ladder.LADDERS`).
    compile_s, solve_s, certificate_s, total_s : float
        cvxpy compile time (0 when the compiled problem was reused), the solver's own solve
        time, the certificate's time, and wall time of :func:`synthesize` [s].
    certificate : Certificate
        The independent a-posteriori check.
    robust : RobustSynthesis or None
        For ``slip_estimate_error > 0``: the synthesis cover and the rate (None otherwise).
    """

    spec: DesignSpec
    mu: float
    S: NDArray
    P: NDArray
    gains: NDArray
    Y: NDArray
    vertices: NDArray
    solver: str
    status: str
    solver_options: dict
    attempts: tuple[str, ...]
    compile_s: float
    solve_s: float
    certificate_s: float
    total_s: float
    certificate: Certificate = field(repr=False)
    robust: robust.RobustSynthesis | None = None


#: Without (39) the problem is homogeneous (S = 0, Y = 0, mu = 0 is always feasible), so
#: "removing" the performance group means shrinking Psi by this factor instead (a factor of
#: 1e-2 or less makes Clarabel return optimal_inaccurate on the paper's data).
PSI_SHRINK = 0.1


def _diagnose(spec: DesignSpec, solver: str, options: dict, formulation: str) -> tuple[str, ...]:
    """Constraint groups whose removal makes (40) feasible (single groups first, then pairs).

    The performance group is relaxed, not removed: Psi shrunk by :data:`PSI_SHRINK` asks for
    *some* non-trivial invariant ellipsoid.
    """
    optional = [g for g in GROUPS if g != "lyapunov"]
    relaxed = dataclasses.replace(spec, performance_box=spec.performance_box * PSI_SHRINK)
    for size in (1, 2):
        culprits = []
        for drop in itertools.combinations(optional, size):
            keep = [g for g in GROUPS if g not in drop or g == "performance"]
            target = relaxed if "performance" in drop else spec
            try:
                raw = Problem40(keep, formulation).solve(target, solver, **options)
            except SolverFailed:
                continue
            if raw.status == cp.OPTIMAL:
                culprits.append("+".join(drop))
        if culprits:
            return tuple(culprits)
    return ()


_GROUP_FIX = {
    "input": "without the input constraints (35)",
    "state": "without the state constraints (37)",
    "performance": f"with the performance region Psi (39) shrunk {1 / PSI_SHRINK:g}x",
}


def synthesize(
    spec: DesignSpec,
    solver: str = "clarabel",
    *,
    problem: Problem40 | None = None,
    solver_options: dict | None = None,
    diagnose: bool = True,
    fixed: bool = False,
) -> SynthesisResult:
    """Solve problem (40) for ``spec`` and certify the answer.

    The attempts of :func:`~slipbench.design.ladder.ladder` are made in turn: a proof of
    infeasibility ends the search, an answer that is not ``optimal`` or fails the certificate
    moves on to the next attempt, and the first certified answer is returned; every attempt is
    recorded in ``attempts`` (and in the ``tried`` of the error when none succeeds).

    Parameters
    ----------
    spec : DesignSpec
        A checked design (``DesignSpec.from_config`` refuses meaningless ones).
    solver : {"clarabel", "cvxopt", "scs"}
        Conic solver asked first (its ladder, :data:`~slipbench.design.ladder.LADDERS`).
    problem : Problem40, optional
        A problem to re-use (a sweep builds one and re-solves it); a new one by default.
    solver_options : dict, optional
        Settings of ``solver`` merged into every rung of its ladder, the given keys winning
        (e.g. ``{"max_iters": 10}`` for SCS; see :func:`~slipbench.design.ladder.ladder`).
    diagnose : bool
        On infeasibility, re-solve without each constraint group to name the culprit.
    fixed : bool
        Solve the unscheduled problem (one gain for all vertices, see :class:`Problem40`).

    Returns
    -------
    SynthesisResult
        The first certified answer; when none certified, the last attempt's optimal answer
        (``result.certificate.passed`` is then False): the caller decides; the CLI refuses to
        write such a design.

    Raises
    ------
    DesignInfeasible
        The solver proved (40) infeasible (status ``infeasible``); ``groups`` names what makes
        it so.
    SolverFailed
        The solver raised, or its status is neither ``optimal`` nor ``infeasible``
        (``optimal_inaccurate`` and ``infeasible_inaccurate`` included).
    """
    t0 = time.perf_counter()
    if spec.robust:
        return _synthesize_robust(spec, solver, problem, solver_options, fixed, t0)
    problem = (
        problem if problem is not None else Problem40(formulation=spec.formulation, fixed=fixed)
    )
    _check_problem(problem, spec, fixed)
    problems = {problem.formulation: problem}  # another form is built only if it is reached

    def build(form: str) -> Problem40:
        return Problem40(formulation=form, fixed=fixed)

    return _run_ladder(spec, ladder(spec, solver, solver_options), problems, build, t0, diagnose)


def _check_problem(problem: Problem40, spec: DesignSpec, fixed: bool) -> None:
    if problem.fixed != fixed:
        msg = f"problem built with fixed={problem.fixed}, asked for fixed={fixed}"
        raise ValueError(msg)
    if problem.formulation != spec.formulation:
        msg = f"problem built for {problem.formulation!r}, spec asks for {spec.formulation!r}"
        raise ValueError(msg)


def _run_ladder(
    spec: DesignSpec,
    pending: list[Attempt],
    problems: dict,
    build,
    t0: float,
    diagnose: bool,
    *,
    kappa: float | None = None,
    tried: list[str] | None = None,
    compile_s: float = 0.0,
    first: SolveOutcome | None = None,
) -> SynthesisResult:
    """The attempts ``pending`` in turn (see :func:`synthesize`); ``problems`` by form, others
    made by ``build(form)``; ``kappa`` the rate of a robust problem; ``first`` the outcome of
    the first attempt when it was solved already (by the rate search)."""
    tried = [] if tried is None else tried
    rate = {} if kappa is None else {"kappa": kappa}
    while pending:
        attempt = pending.pop(0)
        last = not pending
        form = attempt.formulation
        if form not in problems:
            problems[form] = build(form)
        try:
            raw = first or problems[form].solve(spec, attempt.solver, **rate, **attempt.options)
            first = None
        except SolverFailed as exc:  # a crash under these settings: try the next ones
            tried.append(f"{attempt.describe()}: crashed")
            if last:
                msg = f"{exc} (tried {'; '.join(tried)})"
                raise SolverFailed(msg, None, tuple(tried)) from exc
            pending = after_crash(pending, form)
            continue
        tried.append(f"{attempt.describe()}: {raw.status}")
        compile_s += raw.compile_s
        if raw.status == cp.INFEASIBLE:  # a proof, whatever the settings and the form
            if kappa is not None:  # of this rate only
                raise _robust_infeasible(spec, tried)
            raise _infeasible(spec, attempt, diagnose)
        if raw.status != cp.OPTIMAL:
            if last:
                raise _not_optimal(attempt, raw, tried)
            continue
        result = _certified(spec, raw, attempt, tuple(tried), t0, compile_s)
        if result.certificate.passed or last:
            return result
        tried[-1] += " but fails the certificate"
    msg = "no settings to try"  # pragma: no cover - a ladder is never empty
    raise SolverFailed(msg)


def _synthesize_robust(
    spec: DesignSpec,
    solver: str,
    problem: Problem40 | None,
    solver_options: dict | None,
    fixed: bool,
    t0: float,
) -> SynthesisResult:
    """The robust problem (40): rate search, then the ladder at the best rate, on the covers of
    :data:`COVER_SPLITS` in turn until the certificate passes."""
    tried: list[str] = []
    result = None
    kappa = None
    # the unscheduled design is a baseline to compare with: its coarsest cover only
    for splits in COVER_SPLITS[:1] if fixed else COVER_SPLITS:
        reuse = (
            problem is not None
            and problem.cover_splits == splits
            and problem.fixed == fixed
            and problem.formulation == spec.formulation
        )
        first = (
            problem
            if reuse
            else Problem40(formulation=spec.formulation, fixed=fixed, cover_splits=splits)
        )
        pending = ladder(spec, solver, solver_options)
        search = search_rate(first, spec, pending[0], kappa)
        tried.append(
            f"{splits}x{splits} cover: rate search, {len(search.solves)} solves, "
            + (f"best kappa = {search.kappa:.6g}" if math.isfinite(search.mu) else "none feasible")
        )
        if not math.isfinite(search.mu):
            break  # a finer cover is a subset of this one: it is asked only to certify
        kappa = search.kappa
        problems = {spec.formulation: first}

        def build(form: str, splits: int = splits) -> Problem40:
            return Problem40(formulation=form, fixed=fixed, cover_splits=splits)

        try:
            result = _run_ladder(  # the answer of this cover replaces a coarser one's
                spec,
                pending,
                problems,
                build,
                t0,
                False,
                kappa=search.kappa,
                tried=tried,
                compile_s=search.compile_s,
                first=search.outcome,
            )
        except (DesignInfeasible, SolverFailed):
            if result is None:
                raise
            break
        info = robust.RobustSynthesis(
            slip_estimate_error=float(spec.slip_estimate_error),
            cover_splits=splits,
            cover_boxes=splits * splits,
            kappa=float(search.kappa),
            rate_solves=len(search.solves),
        )
        result = dataclasses.replace(result, robust=info, total_s=time.perf_counter() - t0)
        if result.certificate.passed:
            return result
        tried[-1] += " but fails the certificate"
    if result is not None:
        return result
    raise _robust_infeasible(spec, tried)


def _robust_infeasible(spec: DesignSpec, tried: list[str]) -> DesignInfeasible:
    """No rate of the search gives the robust problem a solution on any synthesis cover."""
    delta = spec.slip_estimate_error
    msg = (
        f"the robust problem (40) at design.slip_estimate_error = {delta:g} has no solution for "
        f"any S-procedure rate searched (tried {'; '.join(tried)})"
    )
    return DesignInfeasible(msg, ("slip_estimate_error",), "a smaller slip_estimate_error")


def _infeasible(spec: DesignSpec, attempt: Attempt, diagnose: bool) -> DesignInfeasible:
    """The error for a proof of infeasibility, naming what makes (40) infeasible."""
    solver, options, form = attempt.solver, attempt.options, attempt.formulation
    groups = _diagnose(spec, solver, options, form) if diagnose else ()
    fixes = [" and ".join(_GROUP_FIX[g] for g in c.split("+")) for c in groups]
    if groups:
        why = f"; it becomes feasible {', or '.join(fixes)}"
    elif diagnose:
        why = "; it stays infeasible after relaxing any one or two constraint groups"
    else:
        why = ""
    msg = f"problem (40) is {cp.INFEASIBLE} with {solver}{why}"
    return DesignInfeasible(msg, groups, why.removeprefix("; "))


def _not_optimal(attempt: Attempt, raw: SolveOutcome, tried: list[str]) -> SolverFailed:
    """The error when the last attempt's status is neither optimal nor infeasible."""
    status = raw.status
    mu_txt = f" (mu = {raw.mu:.6g} not trusted)" if raw.mu is not None else ""
    what = (
        "an inaccurate certificate of infeasibility is not a proof; "
        if status == cp.INFEASIBLE_INACCURATE
        else ""
    )
    msg = (
        f"solver {attempt.solver} returned status {status!r}{mu_txt}: {what}only 'optimal' is "
        f"accepted (tried {'; '.join(tried)})"
    )
    return SolverFailed(msg, status, tuple(tried))


def _certified(spec, raw, attempt: Attempt, tried, t0, compile_s) -> SynthesisResult:
    """P, the gains and the certificate of an optimal solve."""
    S = 0.5 * (raw.S + raw.S.T)
    P = np.linalg.inv(S)
    P = 0.5 * (P + P.T)
    Y = raw.Y
    gains = Y @ P  # K_j = Y_j S^-1
    t_cert = time.perf_counter()
    cert = certify(spec, P, raw.mu, gains)
    t1 = time.perf_counter()
    return SynthesisResult(
        spec=spec,
        mu=raw.mu,
        S=S,
        P=P,
        gains=gains,
        Y=Y,
        vertices=np.array(spec.vertices),
        solver=attempt.solver,
        status=raw.status,
        solver_options=dict(attempt.options),
        attempts=tried,
        compile_s=compile_s,
        solve_s=raw.solve_s,
        certificate_s=t1 - t_cert,
        total_s=t1 - t0,
        certificate=cert,
    )
