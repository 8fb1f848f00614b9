"""The one line a compare that runs out of memory prints: what it needs, and what would fit."""

from __future__ import annotations

import os

from slipbench.closedloop.metrics import METRICS
from slipbench.experiments.prepare import Prepared

__all__ = ["memory_message"]


def memory_message(prep: Prepared, runs: int) -> str:
    """One line: how much the runs need, and how many would fit in the memory available now.

    Up to ``CHUNK_RUNS`` runs every controller's full traces are held; beyond, a chunk of that
    many runs of one controller at a time plus the per-run metrics, so fewer runs do not help
    then, a shorter trajectory does.
    """
    from slipbench.experiments.compare import CHUNK_RUNS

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
