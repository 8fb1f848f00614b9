"""The S-procedure rate of the robust problem (40): the ``kappa`` with the smallest ``mu``.

The invariance LMI (b) of the robust problem (:mod:`slipbench.design.formulation`) holds
for a fixed rate ``kappa`` in (0, 1); ``kappa S`` would be bilinear, so ``kappa`` is no
decision variable: :func:`search_rate` picks it by a scan and golden-section steps on
``log(1 - kappa)``, each step one solve of a :class:`~slipbench.design.formulation.Problem40`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cvxpy as cp

from slipbench.design.formulation import Problem40, SolveOutcome
from slipbench.design.ladder import Attempt
from slipbench.design.spec import DesignSpec
from slipbench.errors import SolverFailed

__all__ = [
    "GOLDEN_STEPS",
    "RATE_FLOOR",
    "RATE_MAX",
    "RATE_START",
    "RATE_STEP",
    "RateSearch",
    "search_rate",
]

#: The rate search (:func:`search_rate`): ``r = 1 - kappa`` scanned down from ``T_m`` times
#: :data:`RATE_START` [1/s] (at most :data:`RATE_MAX`) by the factor :data:`RATE_STEP` to
#: ``T_m`` times :data:`RATE_FLOOR` [1/s], then :data:`GOLDEN_STEPS` golden-section solves on
#: ``log r``.
RATE_START, RATE_MAX, RATE_STEP, RATE_FLOOR, GOLDEN_STEPS = 1.0, 0.5, 10**0.5, 1e-4, 4


@dataclass(frozen=True)
class RateSearch:
    """Outcome of :func:`search_rate`: the best ``kappa`` found and its ``mu`` (inf: none
    feasible), every ``(kappa, mu)`` solved, in order (mu inf when not optimal), the compile
    time, and the solve at the best ``kappa`` (re-used as the ladder's first attempt)."""

    kappa: float
    mu: float
    solves: tuple[tuple[float, float], ...]
    compile_s: float = 0.0
    outcome: SolveOutcome | None = field(default=None, repr=False)


def search_rate(
    problem: Problem40,
    spec: DesignSpec,
    attempt: Attempt,
    around: float | None = None,
    *,
    refine: bool = True,
) -> RateSearch:
    """The S-procedure rate ``kappa`` of the invariance LMI (b) with the smallest ``mu``.

    ``mu(kappa)`` is finite on an interval below one: a ``kappa`` too small asks for more
    contraction than the gains can give, one too close to one leaves no room for the constant
    term (``w' P w <= 1 - kappa`` at ``e = 0``).  With ``r = 1 - kappa`` on a log scale:
    scan down from ``r = T_m * RATE_START`` (a decay rate of 1/s; at most 0.5) by half decades
    to the interval's lower end (the first infeasible ``r`` after a feasible one) or to
    ``T_m * RATE_FLOOR``, or up to 0.5 when nothing below is feasible; when nothing is, the
    same scan on the points half way between (the interval narrows to a point as delta grows
    to the largest that is feasible); then golden-section steps on ``log r`` between the
    neighbours of the best point (an infeasible or failed solve counts as ``mu = inf``).  Each
    solve is one of ``attempt`` (the ladder's first rung); ~9 on the paper config at 0.01,
    ~20 to conclude that none is feasible.
    ``around``: skip the scan and take this ``kappa`` as the best point (a finer cover starts
    from the coarser cover's rate); ``refine=False``: the scan only (enough to tell whether
    some rate is feasible).
    """
    cache: dict[float, float] = {}
    outcomes: dict[float, SolveOutcome] = {}
    compile_s = 0.0

    def mu_at(log_r: float) -> float:
        nonlocal compile_s
        if log_r not in cache:
            try:
                raw = problem.solve(
                    spec, attempt.solver, kappa=1.0 - 10.0**log_r, **attempt.options
                )
                compile_s += raw.compile_s
                ok = raw.status == cp.OPTIMAL and raw.mu is not None
                cache[log_r] = float(raw.mu) if ok else float("inf")
                outcomes[log_r] = raw
            except (SolverFailed, ValueError):
                cache[log_r] = float("inf")
        return cache[log_r]

    step = math.log10(RATE_STEP)
    top = math.log10(RATE_MAX)
    start = min(math.log10(spec.sample_time * RATE_START), top)
    floor = math.log10(spec.sample_time * RATE_FLOOR)
    grid: list[float] = [] if around is None else [math.log10(1.0 - around)]

    def feasible() -> bool:
        return any(map(math.isfinite, cache.values()))

    def scan(offset: float) -> None:  # down from start to the window's lower end, else up
        x = start - offset
        while x >= floor - 1e-12:
            was = feasible()
            grid.append(x)
            if not math.isfinite(mu_at(x)) and was:
                return
            x -= step
        x = start - offset + step
        while x <= top + 1e-12 and not feasible():
            grid.append(x)
            mu_at(x)
            x += step

    if around is None:
        scan(0.0)
        if not feasible():  # a narrow window between the points (near the largest delta)
            scan(0.5 * step)
    best = min(grid, key=mu_at)
    if refine and math.isfinite(mu_at(best)):
        lo, hi = best - step, best + step  # golden section on [lo, hi] (log10 r)
        g = (math.sqrt(5.0) - 1.0) / 2.0
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        for _ in range(GOLDEN_STEPS - 1):
            if mu_at(a) <= mu_at(b):
                hi, b = b, a
                a = hi - g * (hi - lo)
            else:
                lo, a = a, b
                b = lo + g * (hi - lo)
        best = min(cache, key=lambda k: cache[k])
    solves = tuple((1.0 - 10.0**k, v) for k, v in cache.items())
    return RateSearch(1.0 - 10.0**best, cache[best], solves, compile_s, outcomes.get(best))
