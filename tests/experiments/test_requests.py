"""Typed run requests: each checks itself once when it is made, and travels unchanged.

The counting tests prove the "once": one compare (API or command line), margins or sweep
resolves and probes its scheduler once, however many layers it crosses.
"""

from __future__ import annotations

import numpy as np
import pytest

import slipbench
from slipbench.cli import main
from slipbench.errors import OutputError, UsageError
from slipbench.experiments import parallel
from slipbench.experiments.requests import (
    BagOutput,
    Executor,
    LogInput,
    MonteCarlo,
    Record,
    pick,
)

from ..conftest import PAPER_YAML

ADDRESS = "tcp://127.0.0.1:1"  # nothing listens there: only a counted fake probe passes


# ------------------------------------------------------------------ each request checks itself


def test_monte_carlo_checks_runs_and_seed_and_takes_the_config_defaults(paper_config):
    assert MonteCarlo(3, 7) == MonteCarlo(runs=np.int64(3), seed=np.uint64(7))
    assert type(MonteCarlo(np.int64(3)).runs) is int
    sim = paper_config.simulation
    assert MonteCarlo.of(paper_config) == MonteCarlo(sim.runs, sim.seed)
    assert MonteCarlo.of(paper_config, runs=2) == MonteCarlo(2, sim.seed)
    for runs, words in ((0, "runs must be >= 1, found 0"), (-3, "runs must be >= 1, found -3")):
        with pytest.raises(UsageError, match=words):
            MonteCarlo(runs)
    for runs in (2.0, "3", True, None):
        with pytest.raises(UsageError, match="runs must be an integer >= 1, found"):
            MonteCarlo(runs)
    with pytest.raises(UsageError, match=r"^seed: expected an integer in \[0, 2\^64\); found -1$"):
        MonteCarlo(2, -1)
    with pytest.raises(UsageError, match="seed: expected"):
        MonteCarlo(2, 2**64)


def test_record_checks_the_traces_it_keeps():
    assert Record() == Record(None, True)
    assert Record(traces=np.int32(2)).traces == 2
    with pytest.raises(UsageError, match=r"keep must be >= 1 \(Record.traces; run 0"):
        Record(traces=0)
    with pytest.raises(UsageError, match="keep must be an integer >= 1"):
        Record(traces=1.5)
    with pytest.raises(UsageError, match="bands must be True or False, found 'no'"):
        Record(bands="no")


def test_executor_resolves_once_and_carries_its_warnings_and_description():
    here = Executor()
    assert (here.scheduler, here.in_process, here.description, here.warnings) == (
        "none",
        True,
        "serially",
        (),
    )
    assert Executor(None).scheduler == "none"
    assert Executor.of(command="sweep").scheduler == "local"
    assert Executor.of(command="margins").scheduler == "none"
    assert Executor.of(" local ", workers=2).description == "on a local Dask cluster"
    ignored = Executor("none", workers=2, chunk=5).warnings
    assert ignored == (
        "--workers is ignored: it sizes a local cluster (--scheduler local)",
        "--chunk is ignored: it splits the runs into Dask tasks (--scheduler)",
    )
    with pytest.raises(UsageError, match="chunk must be >= 1, found 0"):
        Executor("none", chunk=0)
    with pytest.raises(UsageError, match="--workers must be >= 1, found 0"):
        Executor("local", workers=0)
    with pytest.raises(UsageError, match=r"--workers must be an integer >= 1, found 1\.5"):
        Executor("local", workers=1.5)
    with pytest.raises(UsageError, match="--workers sizes the local cluster"):
        Executor("tcp://h:8786", workers=2)
    with pytest.raises(UsageError, match="--scheduler 'nowhere': expected 'none', 'local'"):
        Executor("nowhere")
    with pytest.raises(UsageError, match=f"--scheduler {ADDRESS}: no Dask scheduler reachable"):
        Executor(ADDRESS)


def test_an_executor_at_an_address_carries_where_it_runs(monkeypatch):
    probes = _count_probes(monkeypatch)
    there = Executor.of(f" {ADDRESS} ", chunk=4)
    assert (there.scheduler, there.description, there.warnings) == (ADDRESS, f"on {ADDRESS}", ())
    assert not there.in_process
    assert probes == [ADDRESS]


def test_log_input_names_its_column_and_refuses_options_without_a_log(tmp_path):
    log = LogInput(tmp_path / "run.csv")
    assert (log.name, log.topics) == ("run", {})
    assert LogInput(tmp_path / "run.csv", "mine").name == "mine"
    assert LogInput(tmp_path / "run.csv", "").name == "run"  # empty: the stem, as before
    assert LogInput.of(None) is None
    assert LogInput.of(None, topics={"pose": None}) is None  # no topic given
    with pytest.raises(UsageError, match=r"^--log-label is for a recorded run: it needs"):
        LogInput.of(None, "mine")
    with pytest.raises(UsageError, match=r"^--log-topic is for a recorded run: it needs"):
        LogInput.of(None, topics={"pose": "/odom"})
    with pytest.raises(UsageError, match="--log-label: expected a column name"):
        LogInput(tmp_path / "run.csv", 3)


def test_log_input_reads_a_csv_and_refuses_topics_for_one(workdir, paper_config):
    trace = slipbench.simulate(paper_config, controller="canudas").write_csv(workdir / "t.csv")
    table = LogInput(trace).read(paper_config)
    assert table.columns["t"].size == 601
    with pytest.raises(UsageError, match=r"t.csv: topics \(pose\) are for a ROS 2 bag"):
        LogInput(trace, topics={"pose": "/odom"}).read(paper_config)


def test_bag_output_names_the_directory_and_checks_before_any_run(tmp_path, paper_config):
    bag = BagOutput.of(tmp_path / "run.db3", config=paper_config)
    assert (bag.path, bag.storage, bag.force) == (tmp_path / "run", "sqlite3", False)
    assert BagOutput.of(tmp_path / "run").storage == "mcap"
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="exists and is not a directory"):
        BagOutput.of(tmp_path / "file")
    with pytest.raises(UsageError, match="--bag-storage 'rosbag1'"):
        BagOutput.of(tmp_path / "run", "rosbag1")
    assert list(tmp_path.iterdir()) == [tmp_path / "file"]  # checked, nothing written


def test_pick_takes_a_request_or_its_keywords_never_both():
    mc = MonteCarlo(3, 1)
    assert pick(mc, MonteCarlo) is mc
    assert pick(None, MonteCarlo, runs=4, seed=2) == MonteCarlo(4, 2)
    with pytest.raises(UsageError, match=r"^runs, seed: give it in the MonteCarlo request or as"):
        pick(mc, MonteCarlo, runs=4, seed=2)


def test_the_api_refuses_a_request_and_its_keywords_together():
    with pytest.raises(UsageError, match="chunk: give it in the Executor request"):
        slipbench.compare(PAPER_YAML, executor=Executor(), chunk=3)
    with pytest.raises(UsageError, match="traces: give it in the Record request"):
        slipbench.compare(PAPER_YAML, record=Record(), keep=2)


# ------------------------------------------------------------------ checked once: the probes


def _count_probes(monkeypatch) -> list[str]:
    """Replace the TCP probe of a scheduler address by one that passes and counts."""
    probes: list[str] = []
    monkeypatch.setattr(
        parallel, "probe_scheduler", lambda address, *a, **k: probes.append(address)
    )
    return probes


def test_one_compare_on_the_command_line_probes_its_scheduler_once(
    workdir, capsys, monkeypatch, paper_gains
):
    (workdir / "artifacts").mkdir()
    paper_gains.save(workdir / "artifacts" / "paper.h5")
    probes = _count_probes(monkeypatch)
    argv = ["compare", "configs/paper.yaml", "--runs", "2", "--controllers", "canudas"]
    argv += ["--no-plots", "--no-html", "--out", "o", "--scheduler", ADDRESS, "--chunk", "1"]
    # 2 runs fit in the first chunk, simulated here: no Dask task, no connection beyond the probe
    assert main(argv) == 0, capsys.readouterr().err
    assert probes == [ADDRESS]
    assert (workdir / "o" / "metrics.csv").exists()


def test_one_compare_through_the_api_probes_its_scheduler_once(monkeypatch, paper_gains):
    probes = _count_probes(monkeypatch)
    res = slipbench.compare(
        PAPER_YAML, paper_gains, runs=2, controllers="canudas", scheduler=ADDRESS
    )
    assert probes == [ADDRESS]
    assert res.runs == 2
    executor = Executor(ADDRESS)
    probes.clear()
    slipbench.compare(PAPER_YAML, paper_gains, mc=MonteCarlo(2), controllers="canudas",
                      executor=executor)  # fmt: skip
    assert probes == []  # the executor given was probed when it was made, not again


def test_one_sweep_probes_its_scheduler_once(tmp_path, monkeypatch, capsys):
    grid = ["--grid", "design.slip.1=0.45", "--cache", str(tmp_path / "cache"), "--no-html"]
    out = ["--out", str(tmp_path / "out")]
    assert main(["sweep", str(PAPER_YAML), *grid, *out, "--scheduler", "none"]) == 0
    probes = _count_probes(monkeypatch)
    # every point cached now: nothing is sent to the scheduler after the probe
    assert main(["sweep", str(PAPER_YAML), *grid, *out, "--scheduler", ADDRESS]) == 0
    assert probes == [ADDRESS]
    assert f"sweep of 1 points over design.slip.1 on {ADDRESS}" in capsys.readouterr().out
