"""Where work runs: in this process, on a new Dask LocalCluster, or on an existing scheduler.

One vocabulary for every command that can run on Dask (``compare``, ``sweep``):

``"none"``
    In this process (``compare``: in order, in chunks above 1000 runs; ``sweep``: serially).
``"local"``
    A new ``LocalCluster`` of ``workers`` single-threaded worker processes (default: one per
    core) on loopback, stopped when the work is done.
any other string
    The address of a running Dask scheduler (``tcp://host:8786``); ``workers`` cannot be given.

``None`` means the command's default (:data:`DEFAULT_SCHEDULER`: in process for ``compare``, a
local cluster for ``sweep``).  This module is generic: it maps a picklable function over
arguments and knows nothing of what it runs (it imports nothing from
:mod:`slipbench.experiments`).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from slipbench.errors import UsageError

__all__ = [
    "DEFAULT_SCHEDULER",
    "IN_PROCESS",
    "LOCAL",
    "dask_client",
    "describe",
    "map_tasks",
    "resolve_scheduler",
    "worker_count",
]

#: In this process.
IN_PROCESS = "none"
#: A new LocalCluster.
LOCAL = "local"
#: What ``scheduler=None`` means for each command.
DEFAULT_SCHEDULER = {"compare": IN_PROCESS, "sweep": LOCAL}


def resolve_scheduler(scheduler: str | None, workers: int | None, command: str) -> str:
    """``"none"``, ``"local"`` or a scheduler address: ``scheduler``, or ``command``'s default.

    Parameters
    ----------
    scheduler : str or None
        ``"none"``, ``"local"``, an address, or None for the default of ``command``.
    workers : int or None
        Size of a new LocalCluster (>= 1).
    command : str
        ``"compare"`` or ``"sweep"`` (see :data:`DEFAULT_SCHEDULER`).

    Raises
    ------
    UsageError
        An empty scheduler, ``workers`` < 1, or ``workers`` with a scheduler address (an
        existing cluster has the workers it has).
    """
    chosen = DEFAULT_SCHEDULER[command] if scheduler is None else str(scheduler).strip()
    if not chosen:
        msg = "--scheduler: expected 'none', 'local' or a scheduler address (tcp://host:8786)"
        raise UsageError(msg)
    if workers is not None and workers < 1:
        msg = f"--workers must be >= 1, found {workers}"
        raise UsageError(msg)
    if chosen not in (IN_PROCESS, LOCAL) and workers is not None:
        msg = "--workers sizes the local cluster; it cannot be used with --scheduler ADDRESS"
        raise UsageError(msg)
    return chosen


def describe(scheduler: str) -> str:
    """Where a resolved scheduler runs the work, for a progress line."""
    if scheduler == IN_PROCESS:
        return "serially"
    if scheduler == LOCAL:
        return "on a local Dask cluster"
    return f"on {scheduler}"


def worker_count(workers: int | None) -> int:
    """The workers to plan for: ``workers``, else one per core of this machine (also for an
    existing cluster, whose size is not asked for)."""
    return workers or os.cpu_count() or 1


@contextlib.contextmanager
def dask_client(scheduler: str, workers: int | None = None) -> Iterator:
    """A Dask client: on a new LocalCluster for ``"local"`` (``workers`` single-threaded worker
    processes, default one per core, on loopback), else on the scheduler at that address.
    Closed (and the cluster stopped) on exit."""
    if scheduler == IN_PROCESS:
        msg = "scheduler 'none' runs in this process: there is no Dask client to open"
        raise UsageError(msg)
    from dask.distributed import Client, LocalCluster

    cluster = None
    if scheduler == LOCAL:
        cluster = LocalCluster(
            n_workers=worker_count(workers),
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


def map_tasks(
    fn: Callable[..., Any],
    args: Sequence[tuple],
    scheduler: str,
    workers: int | None,
    done: Callable[[int, Any], None],
) -> None:
    """Run ``fn(*a)`` for every ``a`` of ``args``; ``done(index, result)`` as each ends.

    With ``scheduler="none"`` in this process, in order; else on Dask (:func:`dask_client`), in
    the order the tasks finish.
    """
    if scheduler == IN_PROCESS:
        for i, a in enumerate(args):
            done(i, fn(*a))
        return
    from dask.distributed import as_completed

    with dask_client(scheduler, workers) as client:
        futures = {client.submit(fn, *a, pure=False): i for i, a in enumerate(args)}
        for fut in as_completed(futures):
            done(futures[fut], fut.result())
