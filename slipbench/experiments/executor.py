"""Running a sweep: the executor (serial or Dask), the per-point cache, and the figures.

The executor is Dask distributed: by default a ``LocalCluster`` of one single-threaded worker
process per core, or an existing scheduler given by address, so the same code path runs on a
laptop and on a cluster.  ``scheduler="none"`` evaluates the points in this process, in order.
Each point's result is cached as ``<cache>/<key>.json`` (see :func:`~.sweep.cache_key`)
as soon as it arrives, so an interrupted or extended sweep computes only new points.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path

from slipbench.config import Config
from slipbench.experiments.sweep import CompareRequest, SweepPoint, cache_key, evaluate_point
from slipbench.io import write_text

__all__ = ["run_sweep"]


def _read_cached(path: Path) -> SweepPoint | None:
    try:
        return SweepPoint.from_json(json.loads(path.read_text(encoding="utf-8")), cached=True)
    except (OSError, ValueError, KeyError, TypeError):
        return None  # unreadable or of an older form: recompute (and overwrite)


def run_sweep(
    configs: Sequence[Config],
    compare: CompareRequest | None,
    *,
    cache: Path,
    force: bool = False,
    scheduler: str | None = None,
    workers: int | None = None,
    on_result: Callable[[int, SweepPoint, str], None] | None = None,
) -> list[SweepPoint]:
    """Evaluate every point (from the cache where possible); results in point order.

    Parameters
    ----------
    configs
        The grid points (validated configs).
    compare
        What to run on certified points, or None.
    cache
        Directory of cached point results.
    force
        Recompute every point.
    scheduler
        ``None``: a new LocalCluster; ``"none"``: serial in this process; else a scheduler
        address such as ``tcp://host:8786``.
    workers
        Size of the LocalCluster (default: one per core).
    on_result
        Called as ``on_result(index, result, source)`` with source ``cached``, ``computed`` or
        ``failed``.
    """
    cache = Path(cache)
    keys = [cache_key(c, compare) for c in configs]
    results: list[SweepPoint | None] = [None] * len(configs)
    todo = []
    for i, key in enumerate(keys):
        hit = None if force else _read_cached(cache / f"{key}.json")
        if hit is not None:
            results[i] = hit
            if on_result:
                on_result(i, hit, "cached")
        else:
            todo.append(i)

    def done(i: int, res: SweepPoint) -> None:
        write_text(cache / f"{keys[i]}.json", json.dumps(res.to_json(), sort_keys=True) + "\n")
        results[i] = res
        if on_result:
            on_result(i, res, "computed" if res.status == "certified" else "failed")

    if todo and scheduler == "none":
        for i in todo:
            done(i, evaluate_point(configs[i], compare))
    elif todo:
        _run_dask(todo, configs, compare, scheduler, workers, done)
    return [r for r in results if r is not None]


def _run_dask(todo, configs, compare, scheduler, workers, done) -> None:
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            host="127.0.0.1",
        )
        client = Client(cluster)
    else:
        client = Client(scheduler, timeout="20s")
    try:
        futures = {client.submit(evaluate_point, configs[i], compare, pure=False): i for i in todo}
        for fut in as_completed(futures):
            done(futures[fut], fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
