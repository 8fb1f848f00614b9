"""A kernel cache that cannot be read, written or found never stops a command (issue 36, 3).

A damaged cache (numba's load raises) runs the numpy reference engine with one warning line
naming the directory; a directory that cannot be written disables the disk cache (never
``__pycache__`` beside the sources) and starts no background compile; a failed save keeps
the compiled kernel in memory.  See slipbench.closedloop.engine.policy's module text.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import pickle
import shutil
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

import slipbench
from slipbench import errors
from slipbench.closedloop.controllers import make_controller
from slipbench.closedloop.controllers.base import ControllerContext
from slipbench.closedloop.engine import compiler, kernel
from slipbench.closedloop.engine import policy as ep
from slipbench.closedloop.simulate import simulate
from slipbench.experiments.prepare import prepare

from ...conftest import PAPER_YAML, ROOT, run_child, run_cli

PACKAGE = Path(slipbench.__file__).resolve().parent

pytestmark = pytest.mark.fault


@pytest.fixture
def notes(monkeypatch):
    """The policy with a fresh memory (before and after: a process that met a damaged cache
    runs numpy from then on), what it says in the returned list."""
    ep._reset()
    said: list[str] = []
    ep.set_listener(said.append)
    yield said
    ep.set_listener(None)
    ep._reset()


def _warnings(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if "kernel cache" in ln or "compiled kernel" in ln]


def _unreadable_kernel(monkeypatch, exc: BaseException) -> list[int]:
    """Make numba's load of the kernel from its disk cache raise ``exc`` (as a truncated or
    garbage file does), with the kernel not compiled in this process; returns the list that
    counts the loads."""
    calls: list[int] = []

    def load(key):
        calls.append(1)
        raise exc

    monkeypatch.setattr(kernel.kernel, "overloads", {})  # not compiled here (restored after)
    monkeypatch.setattr(kernel.kernel._cache._cache_file, "load", load)
    return calls


@pytest.mark.parametrize(
    "exc",
    [
        pickle.UnpicklingError("pickle data was truncated"),
        EOFError("Ran out of input"),
        OSError(errno.EIO, "Input/output error"),
        ValueError("could not convert string to float"),
        zlib.error("Error -3 while decompressing data"),
    ],
    ids=lambda e: type(e).__name__,
)
def test_a_kernel_cache_that_cannot_be_read_runs_numpy_for_the_process(
    notes, monkeypatch, paper_gains, exc
):
    calls = _unreadable_kernel(monkeypatch, exc)
    monkeypatch.setenv(ep.ENV, "compile")
    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 2.0})
    prep = prepare(cfg, ["canudas", "adaptive"])
    context = ControllerContext.from_gains(paper_gains)
    for name in ("canudas", "adaptive"):
        ctrl = make_controller(name, prep.controllers[name], context)
        sc = dataclasses.replace(prep.scenario, engine="compiled")
        tr = simulate(sc, ctrl, 3, 0)
        ref = simulate(dataclasses.replace(sc, engine="numpy"), ctrl, 3, 0)
        assert tr.engine == "numpy"
        np.testing.assert_array_equal(tr.e_true, ref.e_true)  # the numpy engine's numbers
    assert len(calls) == 1  # tried once, then numpy for the rest of the process
    assert len(notes) == 1, notes
    path = kernel.kernel._cache.cache_path
    assert notes[0].startswith(f"warning: the kernel cache in {path} cannot be read")
    assert type(exc).__name__ in notes[0]
    assert "delete that directory" in notes[0]


@pytest.mark.parametrize(
    "exc",
    [EOFError("Ran out of input"), pickle.UnpicklingError("x")],
    ids=["EOFError", "UnpicklingError"],
)
def test_compare_with_an_unreadable_kernel_cache_exits_0_on_numpy(
    notes, workdir, capsys, monkeypatch, paper_gains, exc
):
    # EOFError (an empty data file) was "slipbench: error: aborted", exit 130
    _unreadable_kernel(monkeypatch, exc)
    monkeypatch.setenv(ep.ENV, "compile")
    gains = paper_gains.save(workdir / "g.h5")
    rc, _, err = run_cli(
        capsys,
        "compare",
        "configs/paper.yaml",
        "--set",
        "trajectory.duration=2",
        "--runs",
        "2",
        "--no-plots",
        "--controllers",
        "canudas,adaptive",
        "--gains",
        gains,
        "--out",
        "o",
    )
    assert rc == 0, err
    assert "Traceback" not in err
    assert "slipbench: error" not in err
    lines = _warnings(err)
    assert len(lines) == 1, err
    assert lines[0].startswith(
        f"slipbench: warning: the kernel cache in {kernel.kernel._cache.cache_path}"
    )
    engines = json.loads((workdir / "o" / "metrics.json").read_text())["engine"]
    assert engines == {"canudas": "numpy", "adaptive": "numpy"}
    assert (workdir / "o" / "per_run.csv").is_file()


def _damage(path: Path, how: str) -> None:
    if how == "empty":
        path.write_bytes(b"")
    else:
        path.write_bytes(np.random.default_rng(0).bytes(path.stat().st_size))


def _compare(cwd: Path, env: dict, gains: Path) -> subprocess.CompletedProcess:
    args = ["compare", "configs/paper.yaml", "--set", "trajectory.duration=2", "--runs", "2"]
    args += ["--no-plots", "--controllers", "canudas,adaptive", "--gains", str(gains)]
    return run_child(
        [sys.executable, "-m", "slipbench", *args, "--out", "o"],
        cwd=cwd,
        env={**env, "PYTHONPATH": str(ROOT)},
        timeout=300,
    )


@pytest.mark.parametrize(
    ("files", "how"),
    [("kernel.kernel-*.nbc", "empty"), ("kernel.kernel-*.nbc", "garbage"), ("*.nbi", "garbage")],
)
def test_a_damaged_cache_on_disk_never_stops_compare(workdir, paper_gains, files, how):
    """A copy of the warm cache, its files truncated to nothing (was exit 130, "aborted") or
    overwritten with random bytes (was exit 1, "internal error: UnpicklingError"), under the
    default policy: numpy, one warning naming the directory, no background compile."""
    for args in kernel.every_example():  # warm (a load, or compiled here): the policy asks
        kernel.ready(*args)  # whether every specialisation is cached (kernel.is_cached())
    source = Path(kernel.kernel._cache.cache_path)
    cache = workdir / "numba"
    damaged = cache / source.name
    shutil.copytree(source, damaged)
    hit = sorted(damaged.glob(files))
    assert hit
    for path in hit:
        _damage(path, how)
    env = {k: v for k, v in os.environ.items() if k != ep.ENV}
    env["NUMBA_CACHE_DIR"] = str(cache)
    proc = _compare(workdir, env, paper_gains.save(workdir / "g.h5"))
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = _warnings(proc.stderr)
    assert len(lines) == 1, proc.stderr
    assert f"the kernel cache in {damaged} cannot be read" in lines[0]
    engines = json.loads((workdir / "o" / "metrics.json").read_text())["engine"]
    assert engines == {"canudas": "numpy", "adaptive": "numpy"}
    assert not (cache / ep.LOCK_NAME).exists()  # no background compile into a damaged cache


_WHERE = """
from numba.core.dispatcher import Dispatcher
from slipbench.closedloop.engine import compiler, kernel
for mod in (kernel, compiler):
    for name, obj in vars(mod).items():
        if isinstance(obj, Dispatcher):
            cache = obj._cache
            print(name, getattr(cache, "usable", "-"), getattr(cache, "cache_path", "-"))
print("cached", kernel.is_cached())
"""


def _in_tree() -> set[Path]:
    return {p for p in PACKAGE.rglob("*") if p.suffix in (".nbi", ".nbc")}


def test_an_unwritable_cache_directory_is_never_replaced_by_the_source_tree(tmp_path):
    """numba's own locator falls back to __pycache__ beside the sources when NUMBA_CACHE_DIR
    cannot be written; the kernel's functions (slipbench's locator, no fallback) then have no
    disk cache at all."""
    blocked = tmp_path / "a-file"
    blocked.write_text("not a directory")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(blocked), "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-c", _WHERE], env=env, capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    rows = [ln.split() for ln in proc.stdout.splitlines()]
    assert rows[-1] == ["cached", "False"]
    caches = rows[:-1]
    # kernel, run_block, sin_cos_into, normals_into (the kernel's helpers, its laws and the
    # maths are compiled into run_block, not cached apart)
    assert {row[0] for row in caches} >= {"kernel", "run_block", "sin_cos_into", "normals_into"}
    for name, usable, path in caches:
        assert usable == "False", (name, usable, path)
        assert Path(path).is_relative_to(blocked), (name, path)


def test_compare_with_an_unwritable_cache_runs_numpy_and_promises_no_compile(workdir, paper_gains):
    blocked = workdir / "a-file"
    blocked.write_text("not a directory")
    before = _in_tree()
    env = {k: v for k, v in os.environ.items() if k != ep.ENV}
    env["NUMBA_CACHE_DIR"] = str(blocked)
    proc = _compare(workdir, env, paper_gains.save(workdir / "g.h5"))
    assert proc.returncode == 0, proc.stderr
    lines = _warnings(proc.stderr)
    assert len(lines) == 1, proc.stderr
    assert f"the kernel cache directory {blocked} cannot be written" in lines[0]
    assert "background" not in proc.stderr
    engines = json.loads((workdir / "o" / "metrics.json").read_text())["engine"]
    assert engines == {"canudas": "numpy", "adaptive": "numpy"}
    assert _in_tree() == before
    assert not list(workdir.glob("*.lock"))
    assert not list(workdir.glob("*.log"))


def test_a_lock_that_cannot_be_created_starts_no_background_compile(notes, monkeypatch, tmp_path):
    # the cache directory became unusable after the kernel was imported: the note says so
    # rather than "the kernel is being compiled in the background"
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(blocked))
    monkeypatch.delenv(ep.ENV, raising=False)
    monkeypatch.setattr(kernel, "is_cached", lambda sig=None: False)
    spawned = []
    monkeypatch.setattr(ep, "_spawn", lambda fd, log: spawned.append(log))
    with ep.commands(notes.append):  # as a command runs it: a compile started when it is done
        assert ep.choose(100) == "numpy"
        assert ep.choose(100) == "numpy"
    assert spawned == []
    assert len(notes) == 1, notes
    assert notes[0].startswith(f"warning: the kernel cache directory {blocked} cannot be written")
    assert "background" not in notes[0]


def test_an_empty_numba_cache_dir_keeps_the_lock_and_log_out_of_the_current_directory(
    notes, monkeypatch, tmp_path
):
    # compiler read the variable when it was imported; the policy reads it again for the
    # lock and log: an empty value there is the default too, not Path("") (the cwd)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("NUMBA_CACHE_DIR", "")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv(ep.ENV, raising=False)
    monkeypatch.setattr(kernel, "is_cached", lambda sig=None: False)
    spawned = []
    monkeypatch.setattr(ep, "_spawn", lambda fd, log: spawned.append(log))
    want = tmp_path / "xdg" / "slipbench" / "numba"
    assert ep.cache_dir() == want
    with ep.commands(notes.append):
        assert ep.choose(100) == "numpy"
    assert spawned == [want / ep.LOG_NAME]
    assert (want / ep.LOCK_NAME).is_file()
    assert list(cwd.iterdir()) == []


# tiny cached functions of this file (their cache goes to tmp_path: see _tiny)
def _inner(x):
    return x + 1.0


def _outer(x):
    return _INNER(x) * 2.0


_INNER = None


@pytest.fixture
def tiny(monkeypatch, tmp_path):
    """compiler.jit of _inner/_outer with their cache in ``tmp_path`` (fresh dispatchers
    at each call of the returned function)."""
    monkeypatch.setattr(compiler, "CACHE_ROOT", str(tmp_path))

    def make():
        inner = compiler.jit()(_inner)
        monkeypatch.setitem(globals(), "_INNER", inner)
        return inner, compiler.jit()(_outer)

    return make


def test_a_save_that_fails_keeps_the_compiled_function_and_says_so_once(notes, tiny, monkeypatch):
    # the policy hooks its note in when a kernel is about to be used (ep.choose): hooked here,
    # so the test does not depend on an earlier test having chosen an engine
    monkeypatch.setattr(compiler, "save_failed", ep.not_saved)
    inner, outer = tiny()
    path = Path(inner._cache.cache_path)
    full = OSError(errno.ENOSPC, "No space left on device", str(path / "x.nbc.tmp"))

    def no_space(name, data):
        raise full

    for f in (inner, outer):
        f._cache._cache_file._save_data = no_space  # after the index: as a full disk does
    assert outer(1.0) == 4.0  # both compiled, neither saved
    assert inner(1.0) == 2.0
    assert notes == [
        f"warning: the compiled kernel cannot be saved in {path} (OSError: No space left on "
        "device): it runs in this process only and a later run compiles it again (free space "
        "there, or set NUMBA_CACHE_DIR to another directory)"
    ]
    assert list(path.glob("*.nbi")) == []  # no index naming a data file that is not there


def test_a_damaged_cache_of_a_called_function_is_a_cache_error_not_a_typing_error(tiny):
    # the kernel compiles run_block and command while it is typed; numba wraps what their
    # cache load raises in a TypingError
    from numba import types

    inner, outer = tiny()
    assert outer(1.0) == 4.0  # compiled and saved
    path = Path(inner._cache.cache_path)
    for nbc in path.glob("test_kernel_cache._inner-*.nbc"):
        nbc.write_bytes(b"")
    for nbi in path.glob("test_kernel_cache._outer-*.nbi"):
        nbi.unlink()  # the outer function compiles, loading the inner one
    _, outer = tiny()
    with pytest.raises(errors.KernelCacheError, match="cannot be read \\(EOFError") as info:
        compiler.compile_guarded(outer, (types.float64,))
    assert info.value.path == str(path)


def test_an_eof_error_inside_a_command_is_not_reported_as_an_abort(workdir, capsys, monkeypatch):
    # click turns an EOFError a command raises into Abort ("aborted", exit 130, as Ctrl-C)
    import slipbench.api as api

    def truncated(*args, **kwargs):
        raise EOFError("Ran out of input")

    monkeypatch.setattr(api, "load_config", truncated)
    rc, _, err = run_cli(capsys, "compare", "configs/paper.yaml", "--runs", "1")
    assert rc == 1
    assert (
        err.strip()
        .splitlines()[-1]
        .startswith("slipbench: error: internal error: EOFError: Ran out of input")
    )


@pytest.mark.slow
def test_compare_on_a_full_disk_runs_the_kernel_from_memory(workdir, paper_gains):
    """A cold compile (~1 min) whose save fails as a full disk does (the index written, the
    data file not): exit 0 on the compiled kernel, one warning, no index left behind."""
    code = (
        "import errno, sys\n"
        "from numba.core import caching\n"
        "def full(self, name, data):\n"
        "    raise OSError(errno.ENOSPC, 'No space left on device', name)\n"
        "caching.IndexDataCacheFile._save_data = full\n"
        "from slipbench.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    cache = workdir / "numba"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), ep.ENV: "compile"}
    env["PYTHONPATH"] = str(ROOT)
    gains = paper_gains.save(workdir / "g.h5")
    args = ["compare", "configs/paper.yaml", "--set", "trajectory.duration=2", "--runs", "2"]
    args += ["--no-plots", "--controllers", "canudas", "--gains", str(gains), "--out", "o"]
    proc = run_child(
        [sys.executable, "-c", code, *args],
        cwd=workdir,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    lines = _warnings(proc.stderr)
    assert len(lines) == 1, proc.stderr
    assert "the compiled kernel cannot be saved in" in lines[0]
    assert "No space left on device" in lines[0]
    engines = json.loads((workdir / "o" / "metrics.json").read_text())["engine"]
    assert engines == {"canudas": "compiled"}
    assert list(cache.rglob("*.nbi")) == []


def test_the_cache_key_follows_every_source_the_kernel_is_compiled_from(monkeypatch):
    """numba's own key is the function's file alone: a kernel law edited in its controller's
    module, or a law added (every kind code after it renumbered), would load a stale kernel."""
    from slipbench.closedloop.controllers import canudas
    from slipbench.closedloop.engine import laws, maths

    before = compiler.stamp()
    assert compiler.stamp() == before
    for module in (canudas, maths, laws, kernel):
        assert module.__file__ in compiler.sources(), module
    real = compiler._file_hash

    def edited(path):
        return real(path) + (b"an edit" if path == canudas.__file__ else b"")

    monkeypatch.setattr(compiler, "_file_hash", edited)
    assert compiler.stamp() != before
    monkeypatch.setattr(compiler, "_file_hash", real)
    assert compiler.stamp() == before
    monkeypatch.setitem(laws._LAWS, "aa_first", lambda law, V, m, b, r0, r1: None)
    assert laws.kinds()["aa_first"] == 0  # every other law's code moved up by one
    assert compiler.stamp() != before


def test_the_engine_names_no_controller():
    """The kernel dispatches by the registry: no controller's name in the generic layer."""
    from slipbench.closedloop.controllers import registry
    from slipbench.closedloop.engine import laws

    engine = Path(kernel.__file__).parent
    texts = {p.name: p.read_text().lower() for p in engine.glob("*.py")}
    texts["simulate.py"] = (engine.parent / "simulate.py").read_text().lower()
    names = {*registry.names(), *laws.kinds()}
    for file, text in texts.items():
        for name in names:
            assert name not in text, (file, name)
