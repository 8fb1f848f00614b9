"""Shared fixtures: the paper config and one solved design per test session."""

from __future__ import annotations

import os
import shutil
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import pytest
from hypothesis import settings

from slipbench.config import config_sha256, dump_yaml, load_config
from slipbench.design import synthesis
from slipbench.design.gains import CertifiedGains
from slipbench.design.spec import DesignSpec

from . import solve_memo

# Property tests draw the same examples on every run, so CI is reproducible; run with
# `--hypothesis-profile explore` to draw new ones.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("ci")

# The suite tests the engine it asks for: the compiled kernel, compiled in the foreground when
# it is not cached (and the commands it runs inherit this); the first-run policy has its own
# tests (tests/closedloop/engine/test_policy.py).
os.environ.setdefault("SLIPBENCH_KERNEL", "compile")

# one solve per distinct design per pytest run (tests/solve_memo.py)
MEMO_ON = solve_memo.install()

ROOT = Path(__file__).resolve().parents[1]
PAPER_YAML = ROOT / "configs" / "paper.yaml"


@pytest.fixture(scope="session")
def paper_config():
    return load_config(PAPER_YAML)


@pytest.fixture(scope="session")
def paper_spec(paper_config):
    return DesignSpec.from_config(paper_config)


@pytest.fixture(scope="session")
def paper_result(paper_spec):
    return synthesis.synthesize(paper_spec, "clarabel")


@pytest.fixture(scope="session")
def paper_gains(paper_config, paper_result):
    """The paper design as certified gains (what synth writes)."""
    return CertifiedGains.from_synthesis(
        paper_result,
        config_sha256=config_sha256(paper_config),
        config_name=paper_config.name,
        config_yaml=dump_yaml(paper_config),
    )


@pytest.fixture(scope="session")
def paper_synth(paper_config):
    """The paper design as ``slipbench.synthesize`` (and synth) makes it: the scheduled design,
    the unscheduled one (infeasible on the paper config) and the slip-error figures."""
    import slipbench

    return slipbench.synthesize(paper_config)


@pytest.fixture(scope="session")
def paper_analysed(paper_gains):
    """The paper design with its slip-estimate error figures at delta_a = 0.01, as synth
    stores them (simulation.noise.slip_std of the paper config)."""
    return paper_gains.analysed(0.01, "simulation.noise.slip_std")


@pytest.fixture
def no_solve_memo(monkeypatch):
    """Every solve of the test is a real one (for a test that counts what a solve does)."""
    monkeypatch.setattr(solve_memo.MEMO, "enabled", False)


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A fresh working directory holding ``configs/`` (copied from the repository)."""
    monkeypatch.chdir(tmp_path)
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    return tmp_path


def pytest_sessionstart(session):
    """With worker processes (``pytest -n 2``, pytest-xdist), compile every specialisation of
    the kernel (each law on each plant) into numba's cache once, here, before they start, in as
    many processes as workers (measured on a fresh cache, 2 cores: 72 s against 105 s in one):
    workers would otherwise compile the same ones at the same time, and a test's outcome would
    depend on which ones earlier tests had compiled (the policy asks for all)."""
    if getattr(session.config.option, "numprocesses", None) and not hasattr(
        session.config, "workerinput"
    ):
        from slipbench.closedloop.engine import kernel

        if not kernel.is_cached():
            session.config.get_terminal_writer().line(
                "compiling the kernel (every law, each plant) once, before the workers start ..."
            )
            asked = session.config.option.numprocesses
            workers = max(1, min(asked if isinstance(asked, int) else 2, os.cpu_count() or 1))
            with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
                list(pool.map(_compile_specialisations, range(workers), [workers] * workers))


def _compile_specialisations(part: int, parts: int) -> None:
    """Compile every ``parts``-th kernel specialisation from the ``part``-th into numba's
    cache (one of the processes of :func:`pytest_sessionstart`; the cache's saves are locked,
    so they can share it)."""
    from slipbench.closedloop.engine import kernel

    for args in kernel.every_example()[part::parts]:
        kernel.ready(*args)


def pytest_terminal_summary(terminalreporter):
    """Count the bad inputs tried and the faults tested (markers ``bad_input``, ``fault``),
    and what the solve memo saved."""
    if MEMO_ON and (solve_memo.MEMO.hits or solve_memo.MEMO.misses):  # (not with workers)
        terminalreporter.write_sep("-", "solves")
        terminalreporter.write_line(solve_memo.MEMO.summary() or "none")
    counts = {}
    for outcome in ("passed", "failed"):
        for rep in terminalreporter.stats.get(outcome, []):
            if rep.when != "call":
                continue
            for mark in ("bad_input", "fault"):
                if mark in rep.keywords:
                    counts[(mark, outcome)] = counts.get((mark, outcome), 0) + 1
    if counts:
        terminalreporter.write_sep("-", "reliability")
        for mark, label in (("bad_input", "bad inputs tried"), ("fault", "faults tested")):
            ok, bad = counts.get((mark, "passed"), 0), counts.get((mark, "failed"), 0)
            terminalreporter.write_line(f"{label}: {ok + bad} ({ok} passed, {bad} failed)")


def run_cli(capsys, *args):
    """``slipbench ARGS`` in this process: ``(exit code, stdout, stderr)``."""
    from slipbench.cli import main

    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def run_child(argv, *, timeout: float = 600, **options):
    """``argv`` in a child process, its output captured as text; never raises for its exit
    code (``subprocess.run``'s keywords in ``options``: ``cwd``, ``env``, ``preexec_fn``)."""
    import subprocess

    return subprocess.run(
        argv, capture_output=True, text=True, timeout=timeout, check=False, **options
    )
