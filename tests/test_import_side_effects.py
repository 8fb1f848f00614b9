"""Importing slipbench, or simulating with it, changes no process-wide state.

No environment variable (``NUMBA_CACHE_DIR`` was set at import), no glibc ``mallopt`` (the
numpy loop called it), no ``atexit`` hook (a small job registered one that spawned a compile),
no numba configuration, no background process: those are the command line's to set
(``slipbench._entry.run``, ``slipbench.cli``), surprising in a notebook or a Dask worker.
"""

from __future__ import annotations

import json
import os
import sys

import pytest

from .conftest import PAPER_YAML, ROOT, run_child

_CHILD = """
import atexit, ctypes, importlib, json, os, pkgutil, sys

hooks = []  # the modules of the functions registered with atexit
register = atexit.register


def spy(fn, *args, **kwargs):
    hooks.append(getattr(fn, "__module__", None) or repr(fn))
    return register(fn, *args, **kwargs)


atexit.register = spy
mallopt = []
CDLL = ctypes.CDLL


class Spy(CDLL):
    def __getattr__(self, name):
        if name == "mallopt":
            mallopt.append(name)
        return super().__getattr__(name)


ctypes.CDLL = Spy
from numba.core import config  # a program that imported numba before slipbench

before = dict(os.environ), config.CACHE_DIR, atexit._ncallbacks()
import slipbench

modules = [i.name for i in pkgutil.walk_packages(slipbench.__path__, "slipbench.")]
for name in modules:
    importlib.import_module(name)
from slipbench.closedloop.engine import compiler, kernel  # numba's side too

imported = dict(os.environ), config.CACHE_DIR, atexit._ncallbacks()
# a small job while the kernel is not compiled (an empty cache, the default policy)
from slipbench.closedloop.controllers.canudas import Canudas
from slipbench.closedloop.simulate import simulate
from slipbench.config import load_config
from slipbench.experiments.prepare import prepare

prep = prepare(load_config(sys.argv[1], {"trajectory.duration": 2.0}), ["canudas"])
tr = simulate(prep.scenario, Canudas(prep.spec.wheel_base), 2, 0)
ran = dict(os.environ), config.CACHE_DIR, atexit._ncallbacks()
from slipbench import _alloc

print(json.dumps({
    "modules": len(modules),
    "environ": [before[0] == imported[0], before[0] == ran[0]],
    "numba": [before[1] == imported[1], before[1] == ran[1]],
    "atexit": [before[2], imported[2], ran[2]],
    "hooks": [h for h in hooks if str(h).startswith("slipbench")],
    "mallopt": mallopt,
    "allocator": _alloc._DONE,
    "engine": tr.engine,
}))
"""


def test_importing_and_simulating_change_no_process_wide_state(tmp_path):
    cache = tmp_path / "cache"  # empty: the kernel is not compiled there
    env = {k: v for k, v in os.environ.items() if k != "SLIPBENCH_KERNEL"}
    env.update(NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    proc = run_child([sys.executable, "-c", _CHILD, str(PAPER_YAML)], env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["modules"] > 80  # every module of the package
    assert got["environ"] == [True, True]
    assert got["numba"] == [True, True]
    assert got["hooks"] == []
    assert got["atexit"][0] <= got["atexit"][1] == got["atexit"][2]  # numba's own only
    assert got["mallopt"] == []
    assert got["allocator"] is False
    assert got["engine"] == "numpy"
    assert not cache.exists() or not any(cache.glob("slipbench-kernel-compile.*"))


def test_the_command_line_makes_the_settings(workdir, capsys, monkeypatch):
    """glibc's threshold is a command's (slipbench._entry), the policy's notes too."""
    from slipbench import _alloc, _entry

    calls = []
    monkeypatch.setattr(_alloc, "keep_temporaries_on_heap", lambda: calls.append(1) or True)
    monkeypatch.setattr(sys, "argv", ["slipbench", "--version"])
    with pytest.raises(SystemExit) as done:
        _entry.run()
    assert done.value.code == 0
    assert calls == [1]
    assert capsys.readouterr().out.startswith("slipbench ")
