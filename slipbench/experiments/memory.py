"""What a compare needs, checked before it starts; and the one line a compare that runs out of
memory prints: what it needs, and what would fit."""

from __future__ import annotations

import os

from slipbench.closedloop.metrics import METRICS
from slipbench.errors import UsageError
from slipbench.experiments.prepare import Prepared

__all__ = ["CHUNK_RUNS", "MAX_WORK_S", "STEP_COST_S", "check_budget", "memory_message"]

#: Above this many runs an in-process compare runs in chunks of this size and keeps the full
#: traces of the first :data:`~slipbench.api.KEEP_TRACES` runs only: memory grows with runs,
#: not runs x steps.
CHUNK_RUNS = 1000
#: Seconds one controller takes for one step of one run (the compiled kernel, rounded up).
STEP_COST_S = 1e-6
#: The longest simulation accepted without asking for fewer runs [s] (a day).
MAX_WORK_S = 86_400.0


def _free_bytes() -> int:
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 0


def _need_bytes(runs: int, steps: int, n_ctrl: int) -> int:
    """Memory of ``runs`` runs: every trace up to ``CHUNK_RUNS`` runs, else a chunk of one law
    at a time plus every run's metrics."""
    metrics = 8 * len(METRICS) * n_ctrl
    if runs <= CHUNK_RUNS:
        return runs * (8 * steps * (7 + 2 + 16 * n_ctrl) + metrics)
    return 8 * steps * CHUNK_RUNS * (7 + 2 + 16) + runs * metrics


def check_budget(runs: int, steps: int, n_ctrl: int, points: int = 1, what: str = "") -> None:
    """Refuse, before any work, ``runs`` runs (on each of ``points`` grid points) that need
    more memory than is available now or more than :data:`MAX_WORK_S` of simulation.

    Raises
    ------
    UsageError
        Naming what the runs need and how many runs would fit.
    """
    work = float(runs) * steps * n_ctrl * points * STEP_COST_S
    free = _free_bytes()
    need = _need_bytes(runs, steps, n_ctrl)
    by_time = int(MAX_WORK_S / (steps * n_ctrl * points * STEP_COST_S))
    fits = by_time
    if free:
        lo, hi = 0, max(runs, 1)
        while lo < hi:  # the most runs whose memory fits in 80 % of what is free
            mid = (lo + hi + 1) // 2
            lo, hi = (mid, hi) if _need_bytes(mid, steps, n_ctrl) <= 0.8 * free else (lo, mid - 1)
        fits = min(fits, lo)
    if work <= MAX_WORK_S and (not free or need <= 0.8 * free):
        return
    where = f" on each of {points} grid points" if points > 1 else ""
    msg = (
        f"{what or 'compare'}: {runs} runs{where} of {steps} steps with {n_ctrl} controllers "
        f"need about {need / 1e9:.3g} GB (available: {free / 1e9:.3g} GB) and {work / 3600:.3g} h "
        f"of simulation (at most {MAX_WORK_S / 3600:.0f} h); at most {fits} runs would fit "
        "(use fewer --runs, a shorter trajectory.duration, or fewer --controllers)"
    )
    raise UsageError(msg)


def memory_message(prep: Prepared, runs: int) -> str:
    """One line: how much the runs need, and how many would fit in the memory available now.

    Up to ``CHUNK_RUNS`` runs every controller's full traces are held; beyond, a chunk of that
    many runs of one controller at a time plus the per-run metrics, so fewer runs do not help
    then, a shorter trajectory does.
    """
    steps, n_ctrl = prep.scenario.steps, len(prep.controllers)
    metrics = 8 * len(METRICS) * n_ctrl  # per run, kept for every run
    try:
        free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        free = 0
    if runs <= CHUNK_RUNS:
        per_run = 8 * steps * (7 + 2 + 16 * n_ctrl) + metrics  # noise, slip, every trace
        need = runs * per_run
        fit = f"; about {max(int(0.8 * free // per_run), 0)} runs would fit now" if free else ""
    else:
        need = 8 * steps * CHUNK_RUNS * (7 + 2 + 16) + runs * metrics  # one chunk, one law
        fit = f" (they run in chunks of {CHUNK_RUNS}: fewer runs hardly help)"
    return (
        f"out of memory: {runs} runs of {steps} steps with {n_ctrl} controllers need about "
        f"{need / 1e9:.1f} GB{fit} (use fewer --runs, a shorter trajectory.duration, or fewer "
        "--controllers)"
    )
