"""Running a sweep: the executor (serial or Dask), the per-point cache, and the figures.

The executor is Dask distributed: by default a ``LocalCluster`` of one single-threaded worker
process per core, or an existing scheduler given by address, so the same code path runs on a
laptop and on a cluster.  ``scheduler="none"`` evaluates the points in this process, in order.
Each point's result is cached as ``<cache>/<key>.json`` (see :func:`~.sweep.cache_key`)
as soon as it arrives, so an interrupted or extended sweep computes only new points.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from slipbench.config import Config
from slipbench.experiments.sweep import CompareRequest, SweepPoint, cache_key, evaluate_point
from slipbench.io import write_text

__all__ = ["dask_client", "map_tasks", "run_sweep"]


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


@contextlib.contextmanager
def dask_client(scheduler: str | None, workers: int | None) -> Iterator:
    """A Dask client: a new LocalCluster (one single-threaded worker process per core, or
    ``workers``, on loopback) when ``scheduler`` is None, else the scheduler at that address.
    Closed (and the cluster stopped) on exit."""
    from dask.distributed import Client, LocalCluster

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
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def map_tasks(fn, args: Sequence[tuple], scheduler: str | None, workers: int | None, done) -> None:
    """Run ``fn(*a)`` for every ``a`` of ``args`` on Dask; ``done(index, result)`` as each ends."""
    from dask.distributed import as_completed

    with dask_client(scheduler, workers) as client:
        futures = {client.submit(fn, *a, pure=False): i for i, a in enumerate(args)}
        for fut in as_completed(futures):
            done(futures[fut], fut.result())


def _run_dask(todo, configs, compare, scheduler, workers, done) -> None:
    map_tasks(
        evaluate_point,
        [(configs[i], compare) for i in todo],
        scheduler,
        workers,
        lambda k, res: done(todo[k], res),
    )
