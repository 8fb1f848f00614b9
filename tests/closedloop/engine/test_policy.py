"""The first-run policy (issue 23, point 4): while the kernel is not in numba's cache, a small
job runs the numpy reference loop and the kernel compiles in a background process."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import slipbench
from slipbench.closedloop.controllers import make_controller
from slipbench.closedloop.controllers.base import ControllerContext
from slipbench.closedloop.engine import policy as ep
from slipbench.closedloop.simulate import simulate
from slipbench.errors import UsageError
from slipbench.experiments.prepare import prepare

from ...conftest import PAPER_YAML, ROOT, run_child


@pytest.fixture
def policy(monkeypatch, tmp_path):
    """The policy as a command runs it (:func:`ep.commands`), with a fresh memory, its cache
    directory ``tmp_path``, what it says in ``said``, and the background start recorded in
    ``spawned`` instead of run; ``start()`` does what the end of the command does."""
    import slipbench.closedloop.engine.compiler  # noqa: F401 (the kernel's cache directory first)

    ep._reset()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # the policy's lock and log only
    monkeypatch.delenv(ep.ENV, raising=False)
    said, spawned = [], []
    monkeypatch.setattr(ep, "_spawn", lambda fd, log: spawned.append(log))
    command = ep.commands(said.append)
    command.__enter__()

    def start() -> None:
        ep.start_wanted()

    def cached(value: bool) -> None:
        from slipbench.closedloop.engine import kernel

        monkeypatch.setattr(kernel, "is_cached", lambda sig=None: value)

    yield type(
        "Policy",
        (),
        {
            "said": said,
            "spawned": spawned,
            "cached": staticmethod(cached),
            "start": staticmethod(start),
        },
    )
    command.__exit__(None, None, None)
    ep.set_listener(None)
    ep._reset()


def test_a_small_job_with_a_cold_cache_runs_numpy_and_compiles_in_the_background(policy, tmp_path):
    policy.cached(False)
    assert ep.choose(20 * 600) == "numpy"
    assert ep.choose(20 * 600) == "numpy"  # every simulation of the command: one start, one line
    assert policy.spawned == []  # not while the command runs: when it exits
    policy.start()
    assert policy.spawned == [tmp_path / ep.LOG_NAME]
    assert len(policy.said) == 1
    assert policy.said[0].startswith("kernel not compiled yet: ran the numpy reference engine")
    assert str(tmp_path / ep.LOG_NAME) in policy.said[0]


def test_a_warm_cache_runs_the_kernel_and_starts_nothing(policy):
    policy.cached(True)
    assert ep.choose(20 * 600) == "compiled"
    assert policy.spawned == []
    assert policy.said == []


def test_a_big_job_with_a_cold_cache_compiles_in_the_foreground_and_says_so(policy):
    policy.cached(False)
    assert ep.choose(ep.SMALL_JOB) == "compiled"
    assert policy.spawned == []
    assert policy.said == ["compiling the simulation kernel (once, ~10 s per controller kind) ..."]


def test_the_job_size_decides_not_each_simulation(policy, monkeypatch, paper_gains):
    policy.cached(False)
    law = object()  # a law the kernel can run
    assert ep.resolve(None, "compiled", law, ep.SMALL_JOB * 2) == "compiled"
    ep._reset()
    assert ep.resolve(None, "compiled", law, 100) == "numpy"
    # a compare hands every simulation (each controller, each chunk) the size of the whole job
    from slipbench.experiments import compare
    from slipbench.experiments.requests import MonteCarlo

    sizes, real = [], compare.simulate

    def spy(*args, job_steps=None, **kwargs):
        sizes.append(job_steps)
        return real(*args, engine="numpy", job_steps=job_steps, **kwargs)

    monkeypatch.setattr(compare, "simulate", spy)
    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 2.0})
    prep = prepare(cfg, ["canudas", "slip_compensated"])
    compare.simulate_compare(prep, paper_gains, MonteCarlo(runs=3, seed=0))
    assert sizes == [3 * prep.scenario.steps * 2] * 2


def test_the_engine_is_an_argument_resolved_in_one_place(policy, paper_gains):
    policy.cached(True)
    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 2.0})
    prep = prepare(cfg, ["canudas"])
    ctrl = make_controller(
        "canudas", prep.controllers["canudas"], ControllerContext.from_gains(paper_gains)
    )
    compiled = dataclasses.replace(prep.scenario, engine="compiled")
    numpy_sc = dataclasses.replace(prep.scenario, engine="numpy")
    assert simulate(compiled, ctrl, 2, 0).engine == "compiled"  # None: the config's
    assert simulate(numpy_sc, ctrl, 2, 0).engine == "numpy"
    assert simulate(compiled, ctrl, 2, 0, engine="numpy").engine == "numpy"
    assert simulate(numpy_sc, ctrl, 2, 0, engine="compiled").engine == "compiled"
    with pytest.raises(UsageError, match="engine: expected one of compiled, numpy; found 'f'"):
        simulate(compiled, ctrl, 2, 0, engine="f")
    assert ep.resolve("compiled", "numpy", None, 100) == "numpy"  # a law the kernel cannot run
    assert policy.spawned == []


def test_outside_a_command_the_library_starts_no_background_compile(monkeypatch, tmp_path):
    ep._reset()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv(ep.ENV, raising=False)
    said, spawned = [], []
    ep.set_listener(said.append)
    monkeypatch.setattr(ep, "_spawn", lambda fd, log: spawned.append(log))
    from slipbench.closedloop.engine import kernel

    monkeypatch.setattr(kernel, "is_cached", lambda sig=None: False)
    try:
        assert ep.choose(100) == "numpy"
        assert ep.start_wanted() is None
        assert spawned == []
        assert not (tmp_path / ep.LOCK_NAME).exists()
        assert said == [
            "kernel not compiled yet: ran the numpy reference engine (same numbers to 1e-12); "
            "a job of 10,000,000 robot-steps or more, SLIPBENCH_KERNEL=compile, or a slipbench "
            "command compiles it"
        ]
    finally:
        ep.set_listener(None)
        ep._reset()


def test_the_cache_state_is_decided_once_per_process(policy):
    policy.cached(False)
    assert ep.choose(100) == "numpy"
    policy.cached(
        True
    )  # the background compile finished meanwhile: the command goes on as it began
    assert ep.choose(100) == "numpy"


@pytest.mark.parametrize(
    ("value", "warm", "engine"),
    [
        ("compile", False, "compiled"),
        ("numpy", True, "numpy"),
        ("numpy", False, "numpy"),
        ("auto", True, "compiled"),
        (" Compile ", False, "compiled"),
    ],
)
def test_the_environment_variable_forces_an_engine(policy, monkeypatch, value, warm, engine):
    policy.cached(warm)
    monkeypatch.setenv(ep.ENV, value)
    assert ep.choose(100) == engine
    assert policy.spawned == []


def test_an_unknown_policy_is_a_usage_error(policy, monkeypatch):
    monkeypatch.setenv(ep.ENV, "fast")
    with pytest.raises(UsageError, match="SLIPBENCH_KERNEL='fast': use one of auto, compile"):
        ep.choose(100)


def test_the_lock_keeps_to_one_background_compile(policy, tmp_path):
    held = ep._lock_fd(tmp_path)  # another process's compile, as far as the policy can tell
    assert held is not None
    try:
        assert ep.compile_in_background() is None
        assert policy.spawned == []
        t0 = time.monotonic()
        assert ep.wait_for_background(timeout=0.5) is True  # running: waited, then gave up
        assert time.monotonic() - t0 >= 0.5
    finally:
        os.close(held)
    assert ep.wait_for_background(timeout=0.5) is False
    assert ep.compile_in_background() == tmp_path / ep.LOG_NAME
    assert policy.spawned == [tmp_path / ep.LOG_NAME]


def test_the_lock_is_held_by_the_child_that_inherits_it(tmp_path):
    # the real start, with a child that only sleeps: the parent's copy is closed at once, the
    # lock stays held while the child lives and is free when it exits
    fd = ep._lock_fd(tmp_path)
    child = subprocess.Popen(
        [sys.executable, "-c", "import time; time.sleep(1.5)"], pass_fds=(fd,), close_fds=True
    )
    os.close(fd)
    try:
        assert ep._lock_fd(tmp_path) is None
    finally:
        child.wait(timeout=30)
    fd = ep._lock_fd(tmp_path)
    assert fd is not None
    os.close(fd)


def test_simulate_runs_the_reference_loop_when_the_policy_says_numpy(policy, paper_gains):
    policy.cached(False)
    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 2.0})
    prep = prepare(cfg, ["canudas"])
    sc = dataclasses.replace(prep.scenario, engine="compiled")
    ctrl = make_controller(
        "canudas", prep.controllers["canudas"], ControllerContext.from_gains(paper_gains)
    )
    tr = simulate(sc, ctrl, 3, 0)
    assert tr.engine == "numpy"
    assert policy.said
    policy.start()
    assert policy.spawned


def test_the_example_arguments_have_every_scenarios_types(paper_gains):
    # the background compile uses the example; a command then finds exactly its specialisation
    from slipbench.closedloop.engine import kernel
    from slipbench.closedloop.simulate import initial_pose, run_noise

    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 1.0})
    prep = prepare(cfg, ["canudas", "adaptive", "adaptive_lp", "ltv_unicycle"])
    sc = prep.scenario
    metric_spec = sc.metric_spec(paper_gains.P, prep.spec.error_max)
    pose0 = initial_pose(sc.ref_poses[0], sc.initial_error)
    context = ControllerContext.from_gains(paper_gains)
    every = kernel.signatures()
    assert len(set(every)) == len(every)  # every law on each plant: each its own
    for name, params in prep.controllers.items():
        law = make_controller(name, params, context).kernel_law()
        want = kernel.signature(kernel.example_arguments(type(law).law))
        assert want in every
        for z in (None, run_noise(0, 5, sc.steps)):
            args = kernel.arguments(law, sc, sc.slip, z, pose0, metric_spec, 2, 5, 7, 3)
            assert kernel.signature(args) == want, name


_CHECK = """
import sys, time
import slipbench.closedloop.simulate  # a command has imported it when it asks
from slipbench.closedloop.engine import kernel
if sys.argv[1] == "stale":  # a kernel law registered after the cache was written
    from slipbench.closedloop.engine.laws import kernel_law
    kernel_law("zz_added")(lambda law, V, m, b, r0, r1: None)
t = time.perf_counter()
cached = kernel.is_cached(kernel.signature())  # the specialisation the test compiled
print(cached, time.perf_counter() - t)
"""


def _is_cached(cache: Path, how: str = "fresh") -> tuple[bool, float]:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-c", _CHECK, how], env=env, capture_output=True, text=True, check=True
    )
    cached, seconds = proc.stdout.split()
    return cached == "True", float(seconds)


def test_the_cache_check_is_cheap_and_follows_numbas_index(tmp_path):
    from slipbench.closedloop.engine import compiler, kernel

    # measured 0.13 s on a loaded 2-core machine (numba's first typeof of the arguments)
    assert _is_cached(tmp_path / "empty") == (False, pytest.approx(0.0, abs=0.5))
    kernel.ready(*kernel.example_arguments())  # compiled here, or loaded: in this cache now
    assert kernel.is_cached(kernel.signature())  # (the others: as earlier tests left them)
    cache = Path(compiler.CACHE_ROOT)  # NUMBA_CACHE_DIR, or the user cache when unset
    cached, seconds = _is_cached(cache)  # a new process: read from the disk cache
    assert cached
    assert seconds < 0.5
    assert _is_cached(cache, "stale")[0] is False


def _kill_background(cache: Path) -> None:
    """Stop the background compile a test started (its id is in the lock file)."""
    text = (cache / ep.LOCK_NAME).read_text().strip() if (cache / ep.LOCK_NAME).exists() else ""
    if text:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(int(text), signal.SIGTERM)


def test_a_first_compare_with_an_empty_cache_runs_numpy_and_says_so(workdir, paper_gains):
    gains = paper_gains.save(workdir / "g.h5")
    cache = workdir / "numba"
    env = {k: v for k, v in os.environ.items() if k != ep.ENV}
    env.update(NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    args = ["compare", "configs/paper.yaml", "--set", "trajectory.duration=5", "--runs", "3"]
    args += ["--controllers", "canudas,adaptive", "--gains", str(gains), "--out", "o"]
    t0 = time.perf_counter()
    try:
        proc = run_child(
            [sys.executable, "-m", "slipbench", *args],
            cwd=workdir,
            env=env,
            timeout=600,
        )
        seconds = time.perf_counter() - t0
        assert proc.returncode == 0, proc.stderr
        lines = [ln for ln in proc.stderr.splitlines() if "kernel not compiled yet" in ln]
        assert len(lines) == 1, proc.stderr
        assert f"(log: {cache / ep.LOG_NAME})" in lines[0]
        engines = json.loads((workdir / "o" / "metrics.json").read_text())["engine"]
        assert engines == {"canudas": "numpy", "adaptive": "numpy"}
        assert seconds < 60  # not the minute or two of a compile (a loaded machine)
        assert ep._lock_fd(cache) is None  # the background compile holds the lock
    finally:
        _kill_background(cache)


def test_step_time_excludes_the_cache_check_on_the_first_run_path(policy, paper_gains, monkeypatch):
    # the check happens before the timed loop (the background start when the process exits):
    # a check that takes a second is not in controller_s (step_time_us) of the numpy run
    from slipbench.closedloop.engine import kernel

    def slow_check(sig=None):
        time.sleep(1.0)
        return False

    monkeypatch.setattr(kernel, "is_cached", slow_check)
    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 2.0})
    prep = prepare(cfg, ["canudas"])
    sc = dataclasses.replace(prep.scenario, engine="compiled")
    law = make_controller(
        "canudas", prep.controllers["canudas"], ControllerContext.from_gains(paper_gains)
    )
    t0 = time.perf_counter()
    tr = simulate(sc, law, 2, 0)
    assert time.perf_counter() - t0 >= 1.0  # the check did run
    assert tr.engine == "numpy"
    assert tr.controller_s < 0.5


@pytest.mark.parametrize("value", [None, ""])
def test_a_process_that_imported_numba_first_caches_where_the_cli_does(tmp_path, value):
    """numba reads NUMBA_CACHE_DIR once, at its first import: a program that imported numba
    before slipbench (pytest does, through the test modules) must still cache the kernel in
    slipbench's directory, not beside the sources, or every CLI process compiles it again.
    An empty NUMBA_CACHE_DIR counts as unset.  The library finds the directory without
    setting the variable or numba's configuration."""
    code = (
        "import numba, os\n"
        "from numba.core import config\n"
        "before = config.CACHE_DIR\n"
        "from slipbench.closedloop.engine import kernel\n"
        "print(kernel.kernel._cache._cache_path)\n"
        "print(os.environ.get('NUMBA_CACHE_DIR', '-') or '-', config.CACHE_DIR == before)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    if value is not None:
        env["NUMBA_CACHE_DIR"] = value
    env.update(XDG_CACHE_HOME=str(tmp_path), PYTHONPATH=str(ROOT))
    proc = run_child(
        [sys.executable, "-c", code],
        env=env,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    path, variable, same = proc.stdout.split()
    assert Path(path).is_relative_to(tmp_path / "slipbench" / "numba")
    assert variable == "-"
    assert same == "True"
