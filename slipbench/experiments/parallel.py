"""Where work runs: in this process, on a new Dask LocalCluster, or on an existing scheduler.

One vocabulary for every command that can run on Dask (``compare``, ``sweep``, ``margins``):

``"none"``
    In this process (``compare``: in order, in chunks above 1000 runs; ``sweep``: serially).
``"local"``
    A new ``LocalCluster`` of ``workers`` single-threaded worker processes (default: one per
    core) on loopback, stopped when the work is done.
any other string
    The address of a running Dask scheduler (``tcp://host:8786``); ``workers`` cannot be given.

``None`` means the command's default (:data:`DEFAULT_SCHEDULER`: in process for ``compare`` and
``margins``, a local cluster for ``sweep``).  This module is generic: it maps a picklable
function over arguments and knows nothing of what it runs (it imports nothing from
:mod:`slipbench.experiments`).
"""

from __future__ import annotations

import contextlib
import os
import socket
from collections.abc import Callable, Iterator, Sequence
from typing import Any
from urllib.parse import urlsplit

from slipbench.errors import UsageError

__all__ = [
    "DEFAULT_SCHEDULER",
    "IN_PROCESS",
    "LOCAL",
    "dask_client",
    "describe",
    "map_tasks",
    "probe_scheduler",
    "resolve_scheduler",
    "unused_options",
    "worker_count",
]

#: In this process.
IN_PROCESS = "none"
#: A new LocalCluster.
LOCAL = "local"
#: What ``scheduler=None`` means for each command.
DEFAULT_SCHEDULER = {"compare": IN_PROCESS, "sweep": LOCAL, "margins": IN_PROCESS}
#: Seconds to wait for a scheduler address to accept a connection before any work.
CONNECT_TIMEOUT_S = 5.0
#: Address schemes a Dask scheduler listens on that are checked by a TCP connect.
SCHEMES = ("tcp", "tls")
_EXPECTED = "expected 'none', 'local' or a scheduler address (tcp://host:8786)"


def _host_port(address: str) -> tuple[str, int]:
    """``(host, port)`` of ``tcp://host:port`` (``tls://`` too; ``host:port`` without the
    scheme, and ``tcp://host`` without the port, 8786, as Dask allows).

    Raises
    ------
    UsageError
        When ``address`` is not of that form.
    """
    if "://" not in address and ":" not in address:  # a bare word is a typo, not a host
        msg = f"--scheduler {address!r}: {_EXPECTED}"
        raise UsageError(msg)
    text = address if "://" in address else f"tcp://{address}"
    try:
        parts = urlsplit(text)
        port = parts.port
    except ValueError:
        parts, port = None, None
    if (
        parts is None
        or parts.scheme not in SCHEMES
        or not parts.hostname
        or parts.path not in ("", "/")
        or parts.query
        or parts.fragment
        or parts.username
    ):
        msg = f"--scheduler {address!r}: {_EXPECTED}"
        raise UsageError(msg)
    return parts.hostname, 8786 if port is None else port


def probe_scheduler(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Check that a scheduler listens at ``address`` (a TCP connect, ``timeout`` seconds), so a
    wrong or dead address fails before any work.

    Raises
    ------
    UsageError
        A malformed address, or nothing accepting connections there.
    """
    host, port = _host_port(address)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        why = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        msg = f"--scheduler {address}: no Dask scheduler reachable ({why} within {timeout:g} s)"
        raise UsageError(msg) from None


def resolve_scheduler(scheduler: str | None, workers: int | None, command: str) -> str:
    """``"none"``, ``"local"`` or a scheduler address: ``scheduler``, or ``command``'s default.

    Parameters
    ----------
    scheduler : str or None
        ``"none"``, ``"local"``, an address, or None for the default of ``command``.
    workers : int or None
        Size of a new LocalCluster (>= 1).
    command : str
        ``"compare"``, ``"sweep"`` or ``"margins"`` (see :data:`DEFAULT_SCHEDULER`).

    Raises
    ------
    UsageError
        An empty or malformed scheduler, ``workers`` < 1, ``workers`` with a scheduler address
        (an existing cluster has the workers it has), or an address where no scheduler
        accepts a connection (:func:`probe_scheduler`).
    """
    chosen = DEFAULT_SCHEDULER[command] if scheduler is None else str(scheduler).strip()
    if not chosen:
        msg = f"--scheduler: {_EXPECTED}"
        raise UsageError(msg)
    if chosen not in (IN_PROCESS, LOCAL):
        _host_port(chosen)
    if workers is not None and workers < 1:
        msg = f"--workers must be >= 1, found {workers}"
        raise UsageError(msg)
    if chosen not in (IN_PROCESS, LOCAL) and workers is not None:
        msg = "--workers sizes the local cluster; it cannot be used with --scheduler ADDRESS"
        raise UsageError(msg)
    if chosen not in (IN_PROCESS, LOCAL):
        probe_scheduler(chosen)
    return chosen


def unused_options(scheduler: str, workers: int | None, chunk: int | None = None) -> list[str]:
    """Warnings for options the resolved ``scheduler`` does not use: ``workers`` without a
    local cluster, ``chunk`` without Dask (one line each)."""
    notes = []
    if workers is not None and scheduler == IN_PROCESS:
        notes.append("--workers is ignored: it sizes a local cluster (--scheduler local)")
    if chunk is not None and scheduler == IN_PROCESS:
        notes.append("--chunk is ignored: it splits the runs into Dask tasks (--scheduler)")
    return notes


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
    *,
    client: Any = None,
) -> None:
    """Run ``fn(*a)`` for every ``a`` of ``args``; ``done(index, result)`` as each ends.

    With ``scheduler="none"`` in this process, in order; else on Dask, in the order the tasks
    finish: on ``client`` when one is given (a caller with several batches holds one client,
    and one cluster, for all of them), else on a client of :func:`dask_client` for this batch.
    """
    if scheduler == IN_PROCESS:
        for i, a in enumerate(args):
            done(i, fn(*a))
        return
    from dask.distributed import as_completed

    with contextlib.ExitStack() as stack:
        if client is None:
            client = stack.enter_context(dask_client(scheduler, workers))
        futures = {client.submit(fn, *a, pure=False): i for i, a in enumerate(args)}
        for fut in as_completed(futures):
            done(futures[fut], fut.result())
