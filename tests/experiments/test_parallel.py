"""One scheduler vocabulary for compare and sweep: 'none', 'local', or an address."""

from __future__ import annotations

import csv

import pytest

import slipbench
from slipbench.errors import UsageError
from slipbench.experiments.parallel import (
    DEFAULT_SCHEDULER,
    describe,
    map_tasks,
    resolve_scheduler,
)
from slipbench.experiments.sweep import TIMING_COLUMNS

from ..conftest import PAPER_YAML

TINY = {"design.slip.1": [0.3, 0.45]}  # one certified point, one refused (eta_bar < 0)


def test_none_means_each_commands_documented_default():
    assert DEFAULT_SCHEDULER == {"compare": "none", "sweep": "local", "margins": "none"}
    assert resolve_scheduler(None, None, "margins") == "none"
    assert resolve_scheduler(None, None, "compare") == "none"
    assert resolve_scheduler(None, 2, "sweep") == "local"


@pytest.mark.parametrize("command", ["compare", "sweep"])
def test_the_same_words_mean_the_same_for_both_commands(command):
    import socket

    assert resolve_scheduler("none", None, command) == "none"
    assert resolve_scheduler("local", 2, command) == "local"
    with socket.create_server(("127.0.0.1", 0)) as listening:  # an address is connected to
        address = f"tcp://127.0.0.1:{listening.getsockname()[1]}"
        assert resolve_scheduler(f" {address} ", None, command) == address
    with pytest.raises(UsageError, match="--workers sizes the local cluster"):
        resolve_scheduler("tcp://h:8786", 2, command)
    with pytest.raises(UsageError, match="expected 'none', 'local' or a scheduler address"):
        resolve_scheduler("  ", None, command)


def test_describe():
    assert describe("none") == "serially"
    assert describe("local") == "on a local Dask cluster"
    assert describe("tcp://h:1") == "on tcp://h:1"


def test_map_tasks_in_process_runs_in_order():
    seen = []
    map_tasks(pow, [(2, 3), (3, 2), (5, 0)], "none", None, lambda i, r: seen.append((i, r)))
    assert seen == [(0, 8), (1, 9), (2, 1)]


def test_sweep_with_workers_and_an_address_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(UsageError, match="--workers"):
        slipbench.sweep(PAPER_YAML, TINY, scheduler="tcp://127.0.0.1:1", workers=2, cache=tmp_path)
    assert list(tmp_path.iterdir()) == []


def _rows(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in csv.DictReader(f)]


@pytest.mark.slow
def test_api_sweep_on_local_starts_a_local_cluster(tmp_path):
    """``scheduler="local"`` is a new LocalCluster (it once reached ``Client("local")``)."""
    serial = slipbench.sweep(PAPER_YAML, TINY, scheduler="none", cache=tmp_path / "c1")
    local = slipbench.sweep(PAPER_YAML, TINY, scheduler="local", workers=2, cache=tmp_path / "c2")
    assert [r.status.value for r in local.results] == ["certified", "refused"]
    assert local.to_csv().splitlines()[0] == serial.to_csv().splitlines()[0]
    assert [r.mu for r in local.results] == [r.mu for r in serial.results]
