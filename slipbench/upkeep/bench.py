"""Benchmarks behind ``slipbench bench``.

Every figure is measured in this one process (or, for whole commands, as child processes of it),
repeated; each is reported as ``{"median", "min", "max", "n"}`` and the targets (:data:`TARGETS`,
the performance guide's table) are checked against the median.  Nothing here is certified: these
are wall-clock timings of this machine.

The sizes of every measurement are one :class:`Sizes`: :data:`FULL` (``make bench``, minutes)
or :data:`SMOKE` (``slipbench bench --smoke``, seconds: every section once with tiny sizes, a
check that the command runs, whose figures are not measurements and whose targets are not
judged; ``make test`` runs it).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from slipbench.closedloop.controllers import make_controller, registry
from slipbench.closedloop.controllers.base import ControllerContext
from slipbench.closedloop.simulate import simulate
from slipbench.config import Config, load_config
from slipbench.design.gains import CertifiedGains
from slipbench.design.spec import DesignSpec
from slipbench.experiments.prepare import build_scenario, fast_controllers, prepare

__all__ = [
    "FIGURES",
    "FULL",
    "SMOKE",
    "TARGETS",
    "BenchReport",
    "Sizes",
    "Spread",
    "Target",
    "bench",
    "run_bench",
    "spread",
]

#: Targets (key, comparison, value) checked on the medians.
TARGETS = {
    "sweep_ratio": ("<=", 2.0),
    "lambda_speedup": (">=", 1000.0),
    "sim_canudas_10000": (">=", 4e7),  # noise included
    "sim_adaptive_10000": (">=", 4e7),
    "kernel_speedup": (">=", 10.0),
    "kernel_vector_width": (">=", 4),  # doubles per instruction in the kernel's loops
    "kernel_compile_s": ("<=", 5.0),  # empty cache, whole process
    "kernel_imperfect_ratio": ("<=", 1.5),
    "margins_s": ("<=", 120.0),  # whole process, 20 runs, default controllers
    "compare_100000_runs_peak_rss_mb": ("<=", 1024.0),  # streamed sums, traces of 20 runs
    "compare_100000_runs_s": ("<=", 40.0),  # whole process, 7 controllers, no figures
    "compare_1000_runs_s": ("<=", 2.0),  # whole process, figures included
    "first_compare_s": ("<=", 10.0),  # whole process, empty kernel cache, paper config
    "export_c_ns_per_call": ("<=", 200.0),
    "lambda_lp_exact_us": ("<=", 0.1),
    "lambda_speedup_exact": (">=", 1e4),
    "slip_error_tolerated_s": ("<=", 5.0),  # delta* of the paper design
    "synth_robust_s": ("<=", 30.0),  # a design robust to a slip-estimate error of 0.01
}
#: The figures of ``bench.json`` (:attr:`BenchReport.figures`, in this order): each is the
#: entry of ``details`` at its path, with every spread replaced by its median.
FIGURES: dict[str, tuple[str, ...]] = {
    "synth_compile_s": ("synth", "compile_s"),
    "synth_solve_s": ("synth", "solve_s"),
    "synth_certificate_s": ("synth", "certificate_s"),
    "synth_total_s": ("synth", "total_s"),
    "synth_cached_process_s": ("synth_cached_process_s",),
    "slip_error_tolerated_s": ("slip_error_tolerated_s",),
    "synth_robust_s": ("synth_robust", "total_s"),
    "sweep_resolve_s": ("sweep", "resolve_s"),
    "sweep_solver_s": ("sweep", "solver_s"),
    "lambda_lp_us": ("lambda", "lp_us"),
    "lambda_multilinear_us": ("lambda", "multilinear_us"),
    "lambda_speedup": ("lambda", "speedup"),
    "lambda_lp_exact_us": ("lambda", "lp_exact_us"),
    "lambda_speedup_exact": ("lambda", "speedup_exact"),
    "sim_steps_per_s": ("sim_steps_per_s",),  # controller -> batch -> steps/s
    "sim_cycles_per_step": ("sim_cycles_per_step",),  # controller -> batch -> cycles
    "clock_mhz": ("clock", "mhz"),
    "compare_1000_runs_s": ("compare_1000_runs_s",),
    "runs_exponent": ("scaling", "runs_exponent"),
    "horizon_exponent": ("scaling", "horizon_exponent"),
    "export_c_ns_per_call": ("export_c", "c_ns"),
    "kernel_speedup": ("kernel", "speedup"),
    "kernel_imperfect_ratio": ("kernel_imperfect", "ratio"),
    "margins_s": ("margins_s",),
    "compare_100000_runs_peak_rss_mb": ("compare_100000_runs_peak_rss_mb",),
    "compare_100000_runs_s": ("compare_100000_runs_s",),
    "first_compare_s": ("first_compare_s",),
    "kernel_compile_s": ("kernel", "compile_s"),
    "kernel_vector_width": ("kernel", "vector_width"),
    "kernel_cached_load_s": ("kernel", "cached_load_s"),
    "python_law_us_per_call": ("export_c", "python_us"),
}
#: The slip-estimate error bound of the robust synthesis timed by ``synth_robust_s``.
ROBUST_DELTA = 0.01
#: What ``details`` says of the numba cache of the measurements that need an empty one
#: (``first_compare_s``, ``kernel_compile_s``): empty in a full run, the current one in a
#: smoke run.
EMPTY_CACHE, WARM_CACHE = "empty", "warm (smoke)"


@dataclass(frozen=True)
class Sizes:
    """The sizes of every measurement of the bench (:data:`FULL`: ``make bench``; :data:`SMOKE`:
    ``--smoke``).  The figures keep their names whatever the sizes (``compare_1000_runs_s`` is
    the compare of ``compare_runs`` runs); ``details["sizes"]`` records the ones used.

    Attributes
    ----------
    repeats : int or None
        Repetitions per figure, forced (None: the caller's ``repeats``).
    batch_steps : tuple of (int, int)
        ``(runs, steps)`` of each closed-loop throughput (``sim_steps_per_s``); the last
        batch is the one of the targets ``sim_<controller>_10000``.
    slow_batch_steps : tuple of (int, int)
        The same for the slow (LP-scheduled) controllers, timed once each.
    compare_runs, big_compare_runs : int
        Runs of the compare with figures (``compare_1000_runs_s``) and of the one without
        (``compare_100000_runs_s`` and its peak RSS).
    first_compare_runs : int or None
        Runs of the first compare (None: the config's own).
    compare_plots : bool
        The compares of ``compare_1000_runs_s`` and ``first_compare_s`` draw their figures
        (False: ``--no-plots``, ~2 s less each).
    empty_kernel_cache : bool
        Time ``first_compare_s`` and ``kernel_compile_s`` with an empty numba cache (a new
        ``NUMBA_CACHE_DIR``: the kernel compiles, 30-75 s, and the second first compare waits
        for the background compile).  False: the current cache (the kernel is loaded, the
        figures say :data:`WARM_CACHE`) and no second first compare
        (``first_compare_cached_s`` is NaN).
    kernel_child_synth : bool
        The first child of ``kernel_compile_s`` synthesises the config's gains, as a first
        command on a fresh machine does (False: every child loads the bench's gains).
    sweep_designs, lp_calls : int
        Re-solved designs of the sweep and HiGHS solves of the LP (42), per repeat.
    lambda_batch, lambda_batch_loops, lambda_one_loops : int
        The batch of the scheduling weights' batch timings, and the timings of a batch and of
        one gamma, per repeat.
    scaling_runs : tuple of int
        Runs of the scaling in runs (at least 4: ``runs_exponent_large`` fits from the third).
    scaling_duration : float
        Their horizon [s].
    scaling_horizons : tuple of float
        Horizons of the scaling in horizon [s], of ``scaling_horizon_runs`` runs.
    scaling_horizon_runs : int
        Runs of the scaling in horizon.
    kernel_runs, kernel_steps : int
        Runs and steps of the compiled-vs-numpy and ideal-vs-imperfect kernel timings.
    margins_runs : int
        Runs per evaluation of the timed ``margins`` command (``margins_s``).
    margins_axes : str or None
        Its ``--axes`` (None: every axis).
    robust_synth : bool
        Time the robust synthesis (``synth_robust_s``); False: no robust synthesis is solved
        (its spreads have ``n = 0`` and NaN medians).
    c_law_calls, python_law_calls : int
        Calls per timing of the exported C law and of ``law()``.
    """

    repeats: int | None = None
    batch_steps: tuple[tuple[int, int], ...] = ((1, 600), (100, 600), (1000, 300), (10000, 100))
    slow_batch_steps: tuple[tuple[int, int], ...] = ((1, 60), (100, 10))
    compare_runs: int = 1000
    big_compare_runs: int = 100_000
    first_compare_runs: int | None = None
    compare_plots: bool = True
    empty_kernel_cache: bool = True
    kernel_child_synth: bool = True
    sweep_designs: int = 4
    lp_calls: int = 100
    lambda_batch: int = 1000
    lambda_batch_loops: int = 20
    lambda_one_loops: int = 200
    scaling_runs: tuple[int, ...] = (100, 300, 1000, 3000, 10000)
    scaling_duration: float = 10.0
    scaling_horizons: tuple[float, ...] = (30.0, 60.0, 120.0, 300.0, 600.0)
    scaling_horizon_runs: int = 100
    kernel_runs: int = 10000
    kernel_steps: int = 100
    margins_runs: int = 20
    margins_axes: str | None = None
    robust_synth: bool = True
    c_law_calls: int = 2_000_000
    python_law_calls: int = 2000

    def __post_init__(self) -> None:
        if len(self.scaling_runs) < 4 or len(self.scaling_horizons) < 2:
            msg = "scaling_runs needs at least 4 sizes and scaling_horizons at least 2"
            raise ValueError(msg)


#: The sizes of ``make bench`` (minutes; what the targets are set for).
FULL = Sizes()
#: The sizes of ``slipbench bench --smoke``: every section once with tiny sizes, the kernel's
#: current cache, no figures drawn by the compares, no synthesis in the kernel's children and
#: no robust synthesis (~15-60 s on the paper config, more than the rest of the smoke run
#: together: ``synth_robust_s`` is NaN, its details say so).
SMOKE = Sizes(
    repeats=1,
    batch_steps=((1, 5), (10, 5)),
    slow_batch_steps=((1, 3), (10, 3)),
    compare_runs=10,
    big_compare_runs=100,
    first_compare_runs=2,
    compare_plots=False,
    empty_kernel_cache=False,
    kernel_child_synth=False,
    sweep_designs=2,
    lp_calls=5,
    lambda_batch=10,
    lambda_batch_loops=2,
    lambda_one_loops=2,
    scaling_runs=(2, 4, 8, 16),
    scaling_duration=0.5,
    scaling_horizons=(0.5, 1.0),
    scaling_horizon_runs=4,
    kernel_runs=10,
    kernel_steps=5,
    margins_runs=1,
    margins_axes="delay",
    robust_synth=False,
    c_law_calls=10_000,
    python_law_calls=20,
)

_TIMING_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "slipbench_law.h"
int main(int argc, char **argv)
{
    slipbench_real e[3] = {0.05, -0.03, 0.02}, v[2], s[2], w[2];
    double acc = 0.0, ns;
    long i, n = argc > 1 ? atol(argv[1]) : 2000000;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (i = 0; i < n; ++i) {
        v[0] = 0.5 + 0.9 * (double)(i % 1000) / 1000.0;
        v[1] = 1.4 - 0.9 * (double)(i % 777) / 777.0;
        s[0] = 0.12 + 0.15 * (double)(i % 333) / 333.0;
        s[1] = 0.28 - 0.15 * (double)(i % 555) / 555.0;
        e[0] = 0.01 * (double)(i % 7);
        acc += slipbench_wheels(e, v, s, w) + w[0] + w[1];
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    ns = ((double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec)) / (double)n;
    printf("%.6f %.3f\n", ns, acc);
    return 0;
}
"""


def bench_export_c(gains, repeats: int, workdir: Path, sizes: Sizes = FULL) -> dict:
    """ns per call of the exported C law (double, -O2) in a compiled loop of
    ``sizes.c_law_calls`` calls, and of ``law()`` (``sizes.python_law_calls`` calls)."""
    from slipbench.export import LawData, export_law

    out = workdir / "export-c"
    export_law(LawData.from_gains(gains), out, "c")
    (out / "timing.c").write_text(_TIMING_C, encoding="utf-8")
    exe = out / "timing"
    subprocess.run(
        [
            "cc",
            "-std=c99",
            "-O2",
            "-o",
            str(exe),
            str(out / "timing.c"),
            str(out / "slipbench_law.c"),
            "-I",
            str(out),
            "-lm",
        ],
        check=True,
        capture_output=True,
    )
    run = [str(exe), str(sizes.c_law_calls)]
    c_ns = [
        float(subprocess.run(run, check=True, capture_output=True, text=True).stdout.split()[0])
        for _ in range(repeats)
    ]
    law = gains.law()
    e, v, sl = np.array([[0.05, -0.03, 0.02]]), np.array([[1.0, 0.9]]), np.array([[0.2, 0.15]])
    n = sizes.python_law_calls
    py_us = [_timed(lambda: [law(e, v, sl) for _ in range(n)]) / n * 1e6 for _ in range(repeats)]
    return {"c_ns": spread(c_ns), "python_us": spread(py_us)}


@dataclass(frozen=True)
class Spread:
    """Median, min, max and count of repeated measurements (wall-clock, this machine)."""

    median: float
    min: float
    max: float
    n: int

    def to_json(self) -> dict:
        return {"median": self.median, "min": self.min, "max": self.max, "n": self.n}


@dataclass(frozen=True)
class Target:
    """A benchmark target checked on a median."""

    key: str
    value: float
    rule: str
    met: bool | None  # None: not judged (a smoke run)


@dataclass(frozen=True)
class BenchReport:
    """Everything ``slipbench bench`` measured.

    ``figures`` are the headline medians (the fixed keys of ``bench.json``, :data:`FIGURES`),
    ``details`` the spreads behind them, ``targets`` the checks; ``smoke``: a smoke run
    (:data:`SMOKE` sizes: its figures are not measurements, its targets are not judged).
    """

    figures: dict
    details: dict
    targets: tuple[Target, ...]
    smoke: bool = False

    def to_json(self) -> dict:
        """The ``bench.json`` mapping: the figures, ``smoke``, and ``details`` (with
        ``targets``)."""

        def plain(x):
            if isinstance(x, Spread):
                return x.to_json()
            if isinstance(x, dict):
                return {k: plain(v) for k, v in x.items()}
            return x

        targets = {t.key: {"value": t.value, "target": t.rule, "met": t.met} for t in self.targets}
        return {
            **self.figures,
            "smoke": self.smoke,
            "details": {**plain(self.details), "targets": targets},
        }


def spread(xs) -> Spread:
    """Median, min, max and count of repeated measurements (NaN and ``n = 0`` for none)."""
    a = np.asarray(xs, dtype=float)
    if a.size == 0:
        return Spread(float("nan"), float("nan"), float("nan"), 0)
    return Spread(float(np.median(a)), float(a.min()), float(a.max()), int(a.size))


def _timed(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _slipbench(*args: str, cwd: Path) -> float:
    cmd = [sys.executable, "-m", "slipbench", *args]
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, capture_output=True)
    return time.perf_counter() - t0


def _process(*args: str, cwd: Path, env: dict | None = None) -> tuple[float, float]:
    """Wall seconds and peak resident memory [MB] of one whole ``slipbench`` command."""
    cmd = [sys.executable, "-m", "slipbench", *args]
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - t0
    if status != 0:
        msg = f"{' '.join(args[:3])} ... failed with status {status}"
        raise RuntimeError(msg)
    return seconds, usage.ru_maxrss / 1024.0  # Linux reports kilobytes


def bench_compare_processes(
    config_path: Path,
    gains: Path,
    names: str,
    workdir: Path,
    repeats: int,
    log,
    sizes: Sizes = FULL,
) -> dict:
    """Whole ``slipbench compare`` processes, each a child of this one:

    * ``compare_1000_runs_s``: ``sizes.compare_runs`` (1000) runs of ``names`` with figures
      and report.html, the kernel cached (the normal state);
    * ``compare_100000_runs_s`` and its peak RSS: ``sizes.big_compare_runs`` (100 000) runs,
      ``--no-plots``;
    * ``first_compare_s``: the config's own compare (its runs, or
      ``sizes.first_compare_runs``, and controllers, figures included) with an empty kernel
      cache (``NUMBA_CACHE_DIR`` a new directory) under the default first-run policy
      (:mod:`~slipbench.closedloop.engine.policy`: a small job runs the numpy loop while the
      kernel compiles in the background; ``first_compare_engine`` says which engine ran),
      then, once that background compile is done, ``first_compare_cached_s``, the same again
      with that cache.  Without ``sizes.empty_kernel_cache`` (a smoke run): once, with the
      current cache (``first_compare_cache`` says :data:`WARM_CACHE`), and no second compare
      nor wait (``first_compare_cached_s`` NaN).

    The other children run with ``SLIPBENCH_KERNEL=compile`` (the kernel, cached by this
    process's timings before).
    """
    from slipbench.closedloop.engine.policy import ENV, wait_for_background

    config = str(Path(config_path).resolve())
    common = ("--gains", str(gains))
    kernel_env = {**os.environ, ENV: "compile"}
    log(f"compare with {sizes.compare_runs} runs ...")
    runs = ("--runs", str(sizes.compare_runs))
    plots = () if sizes.compare_plots else ("--no-plots",)
    cmp_args = ("compare", config, *runs, *plots, "--controllers", names, *common)
    thousand = [
        _process(*cmp_args, "--out", str(workdir / "cmp"), cwd=workdir, env=kernel_env)[0]
        for _ in range(max(1, repeats - 1))
    ]
    log(f"compare with {_spaced(sizes.big_compare_runs)} runs (time, peak memory) ...")
    big_runs = ("--runs", str(sizes.big_compare_runs))
    big_args = ("compare", config, *big_runs, "--no-plots", "--controllers", names)
    big_out = ("--out", str(workdir / "cmp-big"))
    big_s, big_mb = _process(*big_args, *common, *big_out, cwd=workdir, env=kernel_env)
    env = {k: v for k, v in os.environ.items() if k != ENV}
    if sizes.empty_kernel_cache:
        log("first compare (empty kernel cache, the default policy) ...")
        cache = workdir / "numba-first"
        env["NUMBA_CACHE_DIR"] = str(cache)
    else:
        log("first compare (the current kernel cache: a smoke run) ...")
    first_runs = (
        () if sizes.first_compare_runs is None else ("--runs", str(sizes.first_compare_runs))
    )
    first = []
    for k in range(2 if sizes.empty_kernel_cache else 1):
        if k == 1:
            log("... and again, once its background compile is done ...")
            wait_for_background(timeout=1800.0, root=cache)
        out = ("--out", str(workdir / f"first-{k}"))
        args = ("compare", config, *first_runs, *plots, *common, *out)
        first.append(_process(*args, cwd=workdir, env=env)[0])
    return {
        "compare_1000_runs_s": spread(thousand),
        "compare_100000_runs_s": big_s,
        "compare_100000_runs_peak_rss_mb": big_mb,
        "first_compare_s": first[0],
        "first_compare_cached_s": first[1] if len(first) > 1 else float("nan"),
        "first_compare_engine": _engines(workdir / "first-0" / "metrics.json"),
        "first_compare_cache": EMPTY_CACHE if sizes.empty_kernel_cache else WARM_CACHE,
    }


def _engines(metrics_json: Path) -> str:
    """The engines a compare ran (``metrics.json``'s ``engine``), e.g. ``"numpy"``; ``"?"``
    when it cannot be read."""
    import json

    try:
        engines = json.loads(metrics_json.read_text(encoding="utf-8"))["engine"]
    except (OSError, ValueError, KeyError, TypeError):
        return "?"
    return ",".join(sorted(set(engines.values())))


def bench_synth(spec: DesignSpec, repeats: int) -> dict:
    from slipbench.design.formulation import Problem40
    from slipbench.design.synthesis import synthesize

    rows = [synthesize(spec, problem=Problem40()) for _ in range(repeats)]
    return {
        key: spread([getattr(r, key) for r in rows])
        for key in ("compile_s", "solve_s", "certificate_s", "total_s")
    }


def bench_slip_error(gains: CertifiedGains, repeats: int) -> Spread:
    """Wall time of ``delta*`` with its refuted bracket (:func:`robust.slip_error_bounds`) of a
    design, as synth computes it for every certified design [s]."""
    from slipbench.design.robust import slip_error_bounds

    def once() -> object:
        return slip_error_bounds(gains.spec, gains.P, gains.gains)

    return spread([_timed(once) for _ in range(repeats)])


def bench_synth_robust(spec: DesignSpec, repeats: int) -> dict:
    """Wall time of the robust synthesis (rate search, solve, certificate) at
    :data:`ROBUST_DELTA`, ``repeats`` times (each builds and compiles its problems); with
    ``repeats = 0`` (a smoke run: :attr:`Sizes.robust_synth` False) nothing is solved and the
    spreads are NaN with ``n = 0`` (the spec is still checked)."""
    from dataclasses import replace

    from slipbench.design.synthesis import synthesize

    robust_spec = replace(spec, slip_estimate_error=ROBUST_DELTA)
    robust_spec.check()
    rows = [synthesize(robust_spec) for _ in range(repeats)]
    if not all(r.certificate.passed for r in rows):  # a timing of a design that certifies
        msg = f"the robust design at slip_estimate_error {ROBUST_DELTA:g} does not certify"
        raise RuntimeError(msg)
    return {key: spread([getattr(r, key) for r in rows]) for key in ("compile_s", "total_s")}


def bench_sweep(spec: DesignSpec, designs: int) -> dict:
    """Re-solve one compiled problem for designs with other R and slip bounds (DPP)."""
    from dataclasses import replace

    from slipbench.design.formulation import Problem40
    from slipbench.design.ladder import LADDERS

    options = LADDERS["clarabel"][0].options  # the settings synth tries first
    problem = Problem40(formulation=spec.formulation)
    problem.solve(spec, **options)  # the first solve compiles
    wall, solver = [], []
    for i in range(designs):
        r = 10.0 * (0.5 + i / designs)
        hi = float(spec.slip_bounds[1]) - 0.01 * (i % 3)
        d = replace(spec, R=np.eye(2) * r, slip_bounds=np.array([spec.slip_bounds[0], hi]))
        t0 = time.perf_counter()
        raw = problem.solve(d, **options)
        wall.append(time.perf_counter() - t0)
        solver.append(raw.solve_s)
        if raw.compile_s != 0.0:  # a timing of the re-solve, whatever the solver's status
            msg = f"sweep design {i} was compiled again instead of re-solved (DPP)"
            raise RuntimeError(msg)
    ratio = np.asarray(wall) / np.asarray(solver)
    return {"resolve_s": spread(wall), "solver_s": spread(solver), "ratio": spread(ratio)}


def bench_lambda(spec: DesignSpec, lp_calls: int, repeats: int, sizes: Sizes = FULL) -> dict:
    """Per-gamma cost of the scheduling weights: the LP (42) by HiGHS (``lp_calls`` solves)
    and constructed exactly, and the multilinear formula (in batches of
    ``sizes.lambda_batch``)."""
    from slipbench.design.scheduling import (
        LPTable,
        exact_lp_weights,
        lp_weights,
        multilinear_weights,
    )

    rng = np.random.default_rng(0)
    A_v = spec.A(spec.vertices)
    g_lp = rng.uniform(spec.gamma_lo, spec.gamma_hi, (lp_calls, 4))
    A_lp = spec.A(g_lp)
    lp = [_timed(lambda a=a: lp_weights(a, A_v)) for a in A_lp]
    n, loops = sizes.lambda_batch, repeats * sizes.lambda_batch_loops
    batch = rng.uniform(spec.gamma_lo, spec.gamma_hi, (n, 4))
    lo, hi = spec.gamma_lo, spec.gamma_hi
    ml_batch = [_timed(lambda: multilinear_weights(batch, lo, hi)) / n for _ in range(loops)]
    one = batch[:1]
    ml_one = [
        _timed(lambda: multilinear_weights(one, lo, hi))
        for _ in range(repeats * sizes.lambda_one_loops)
    ]
    table = LPTable(A_v)
    A_batch = spec.A(batch)
    exact = [_timed(lambda: exact_lp_weights(A_batch, table)) / n for _ in range(loops)]
    # the compiled construction the kernel runs (on the same LP points)
    from slipbench.closedloop.controllers.adaptive import lp_weights_batch as python_form
    from slipbench.closedloop.engine.compiler import compiled as compile_once
    from slipbench.design.scheduling import lp_points

    lp_weights_batch = compile_once(python_form)

    pts = np.ascontiguousarray(lp_points(A_batch))
    out = np.empty((n, 16))
    tri = (table.origin, table.inverse, table.simplices.astype(np.int64))
    lp_weights_batch(pts, *tri, out)  # compile / load
    compiled = [_timed(lambda: lp_weights_batch(pts, *tri, out)) / n for _ in range(loops)]
    lp_us, mlb_us, ml1_us, ex_us, cx_us = (
        spread(np.asarray(x) * 1e6) for x in (lp, ml_batch, ml_one, exact, compiled)
    )
    return {
        "lp_us": lp_us,
        "lp_exact_us": cx_us,
        "lp_exact_numpy_us": ex_us,
        "speedup_exact": lp_us.median / cx_us.median,
        "multilinear_us": mlb_us,
        "multilinear_batch1_us": ml1_us,
        "speedup": lp_us.median / mlb_us.median,
        "speedup_batch1": lp_us.median / ml1_us.median,
    }


def _simulation_seconds(
    cfg: Config,
    spec: DesignSpec,
    art: CertifiedGains,
    name: str,
    batch: int,
    duration: float,
    repeats: int,
    engine: str | None = None,
) -> tuple[list[float], int]:
    """Wall seconds of ``repeats`` simulations (after one warm-up) and the steps of each."""
    from dataclasses import replace

    cfg = cfg.model_copy(
        update={"trajectory": cfg.trajectory.model_copy(update={"duration": duration})}
    )
    sc = build_scenario(cfg, spec)
    if engine is not None:
        sc = replace(sc, engine=engine)
    ctrl = make_controller(
        name, cfg.controllers.enabled().get(name), ControllerContext.from_gains(art)
    )
    # metrics streamed for every run, full traces of run 0 (what a figure of one run needs);
    # noise included: the numpy loop draws it, the kernel computes it in its loop
    kw = {"keep": 1, "metric_spec": sc.metric_spec(art.P, spec.error_max)}
    simulate(sc, ctrl, batch, 0, **kw)  # warm-up: first-touch of the memory
    times = [_timed(lambda: simulate(sc, ctrl, batch, 0, **kw)) for _ in range(repeats)]
    return times, sc.steps


def _steps_per_s(
    cfg: Config, spec: DesignSpec, art, name: str, batch: int, steps: int, repeats: int
) -> dict:
    times, n_steps = _simulation_seconds(
        cfg, spec, art, name, batch, steps * spec.sample_time, repeats
    )
    return spread([batch * n_steps / t for t in times])


def clock(cpuinfo: str = "/proc/cpuinfo") -> dict:
    """The processor clock the cycle counts are computed from: ``mhz``, the median of the
    ``cpu MHz`` lines of ``cpuinfo`` (what the kernel reports: the current clock, or on a
    virtual machine the host's nominal one; boost clocks are not seen), NaN when it cannot be
    read; ``threads``, the threads the kernel runs on (numba's); ``source``, where it came
    from."""
    mhz = []
    try:
        with open(cpuinfo, encoding="utf-8") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "cpu MHz":
                    mhz.append(float(value))
    except (OSError, ValueError):
        mhz = []
    import numba

    return {
        "mhz": float(np.median(mhz)) if mhz else float("nan"),
        "threads": int(numba.get_num_threads()),
        "source": f"{cpuinfo} (cpu MHz)" if mhz else "unknown",
    }


def cycles_per_step(steps_per_s: float, clk: dict) -> float:
    """Core cycles per robot-step of a throughput ``steps_per_s`` on the clock ``clk``
    (:func:`clock`): ``mhz * 1e6 * threads / steps_per_s``, every thread's cycles counted (a
    run of one robot on one thread is counted the same, the other thread idle)."""
    return clk["mhz"] * 1e6 * clk["threads"] / steps_per_s


def runnable(names, art) -> tuple[str, ...]:
    """``names`` without the controllers the design cannot run (see
    :func:`slipbench.experiments.compare.unavailable`)."""
    from slipbench.experiments.compare import unavailable

    left_out = unavailable(names, art)
    return tuple(n for n in names if n not in left_out)


def bench_throughput(cfg: Config, spec: DesignSpec, art, repeats: int, sizes: Sizes = FULL) -> dict:
    """Robot-steps per second of every runnable controller, per batch of
    ``sizes.batch_steps`` (``sizes.slow_batch_steps``, timed once, for the slow ones)."""
    out: dict[str, dict[str, dict]] = {}
    for name in runnable(registry.names(), art):
        lp = registry.get(name).slow
        batches = sizes.slow_batch_steps if lp else sizes.batch_steps
        out[name] = {
            str(b): _steps_per_s(cfg, spec, art, name, b, steps, 1 if lp else repeats)
            for b, steps in batches
        }
    return out


def kernel_process_seconds(
    config_file: Path,
    repeats: int,
    workdir: Path,
    *,
    empty_cache: bool = True,
    gains: Path | None = None,
) -> tuple:
    """Seconds of one ``slipbench.simulate(config_file, controller="canudas")`` in a child
    process run in ``workdir`` with a fresh numba cache there (the kernel compiles), then of
    ``repeats`` more with that cache (cached load); the first child also synthesises the
    config's gains into ``workdir/artifacts``, as a first command on a fresh machine does.
    ``empty_cache=False`` (a smoke run): every child uses the current cache (the first loads
    the kernel too); ``gains``: an artefact every child loads instead (nothing synthesised)."""
    from slipbench.closedloop.engine.policy import ENV

    script = (
        "import sys, time, slipbench; t = time.perf_counter(); "
        "slipbench.simulate(sys.argv[1], *sys.argv[2:], controller='canudas'); "
        "t = time.perf_counter() - t; "
        "from slipbench.closedloop.engine.kernel import vector_width; "
        "print(vector_width(), t)"
    )
    # the compile itself, whatever the first-run policy would do for this small job
    env = {**os.environ, ENV: "compile"}
    if empty_cache:
        env["NUMBA_CACHE_DIR"] = str(workdir / "numba-cache")

    given = () if gains is None else (str(Path(gains).resolve()),)

    def child() -> tuple[int, float]:
        proc = subprocess.run(
            [sys.executable, "-c", script, str(Path(config_file).resolve()), *given],
            cwd=workdir,
            env=env,
            check=True,
            capture_output=True,
            text=True,
        )
        width, seconds = proc.stdout.split()[-2:]
        return int(width), float(seconds)

    width, compile_s = child()  # compiled here: its machine code can be inspected
    return compile_s, [child()[1] for _ in range(repeats)], width


def bench_kernel(
    cfg: Config,
    spec: DesignSpec,
    art,
    repeats: int,
    workdir: Path,
    config_file: Path,
    sizes: Sizes = FULL,
    gains: Path | None = None,
) -> dict:
    """Compiled vs numpy closed loop (adaptive, ``sizes.kernel_runs`` (10 000) runs,
    ``sizes.kernel_steps`` (100) steps, same process), and the kernel's compile and
    cached-load time (:func:`kernel_process_seconds` of ``config_file``, the file ``cfg`` was
    read from; with an empty cache unless a smoke run, ``cache`` says which; without
    ``sizes.kernel_child_synth``, its children load ``gains``, the artefact of ``art``)."""
    runs = sizes.kernel_runs
    out = {}
    for engine in ("compiled", "numpy"):
        times, steps = _simulation_seconds(
            cfg, spec, art, "adaptive", runs, sizes.kernel_steps * spec.sample_time, repeats, engine
        )
        out[engine] = spread([runs * steps / t for t in times])
    compile_s, cached, width = kernel_process_seconds(
        config_file,
        repeats,
        workdir,
        empty_cache=sizes.empty_kernel_cache,
        gains=None if sizes.kernel_child_synth else gains,
    )
    return {
        "vector_width": width,
        "compiled_steps_per_s": out["compiled"],
        "numpy_steps_per_s": out["numpy"],
        "speedup": out["compiled"].median / out["numpy"].median,
        "compile_s": compile_s,
        "cache": EMPTY_CACHE if sizes.empty_kernel_cache else WARM_CACHE,
        "cached_load_s": spread(cached),
    }


def imperfect_config(cfg: Config) -> Config:
    """``cfg`` with every plant imperfection on: one sample of delay, a motor lag of
    tau = 2 T_m (its default sub-steps), a ramp reaching v^M in 10 samples, and 5 % wheel base
    and +-2 % wheel radius error."""
    from slipbench.config import apply_overrides, parse_config

    T, vmax = cfg.sample_time, cfg.robot.max_wheel_speed
    over = {
        "robot.input_delay": 1,
        "robot.motor_time_constant": 2.0 * T,
        "robot.max_wheel_accel": vmax / (10.0 * T),
        "simulation.model_error": {"wheel_base": 0.05, "wheel_radius": [0.02, -0.02]},
    }
    return parse_config(apply_overrides(cfg.model_dump(mode="json"), over), "bench")


def bench_kernel_imperfect(
    cfg: Config, spec: DesignSpec, art, repeats: int, sizes: Sizes = FULL
) -> dict:
    """The compiled kernel's throughput (adaptive, ``sizes.kernel_runs`` (10 000) runs,
    ``sizes.kernel_steps`` (100) steps) in the ideal plant and with every imperfection on
    (:func:`imperfect_config`); ``ratio`` = ideal / imperfect (the cost of the imperfections,
    target <= 1.5)."""
    runs, duration = sizes.kernel_runs, sizes.kernel_steps * spec.sample_time
    out = {}
    for label, c in (("ideal", cfg), ("imperfect", imperfect_config(cfg))):
        times, steps = _simulation_seconds(
            c, spec, art, "adaptive", runs, duration, repeats, "compiled"
        )
        out[label] = spread([runs * steps / t for t in times])
    return {
        "ideal_steps_per_s": out["ideal"],
        "imperfect_steps_per_s": out["imperfect"],
        "ratio": out["ideal"].median / out["imperfect"].median,
    }


def estimator_config(cfg: Config, estimator: str) -> Config:
    """``cfg`` with ``simulation.estimator`` set to ``estimator`` (its default sensors)."""
    from slipbench.config import apply_overrides, parse_config

    over = {"simulation.estimator": estimator}
    return parse_config(apply_overrides(cfg.model_dump(mode="json"), over), "bench")


def bench_kernel_estimator(
    cfg: Config, spec: DesignSpec, art, repeats: int, sizes: Sizes = FULL
) -> dict:
    """The compiled kernel's throughput (adaptive, ``sizes.kernel_runs`` (10 000) runs,
    ``sizes.kernel_steps`` (100) steps) with the oracle and with each slip estimator (its
    sensors measuring and its step, :mod:`~slipbench.closedloop.engine.estimating`), the
    engines interleaved per repeat so that a drift of the machine's speed hits each alike;
    ``<name>_ratio`` = oracle / estimator (the estimator's cost), median of the pairs."""
    runs, duration = sizes.kernel_runs, sizes.kernel_steps * spec.sample_time
    configs = {"oracle": cfg, **{e: estimator_config(cfg, e) for e in ("ekf", "interval")}}
    rates: dict[str, list[float]] = {name: [] for name in configs}
    for _ in range(repeats):
        for name, c in configs.items():
            (t,), steps = _simulation_seconds(
                c, spec, art, "adaptive", runs, duration, 1, "compiled"
            )
            rates[name].append(runs * steps / t)
    out = {f"{name}_steps_per_s": spread(r) for name, r in rates.items()}
    for name in ("ekf", "interval"):
        pairs = [o / e for o, e in zip(rates["oracle"], rates[name], strict=True)]
        out[f"{name}_ratio"] = spread(pairs)
    return out


def _fit_exponent(x, y) -> float:
    """Slope of log(y) against log(x) by least squares."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def bench_scaling(cfg: Config, spec: DesignSpec, art, repeats: int, sizes: Sizes = FULL) -> dict:
    """Simulation time of the adaptive law vs runs (``sizes.scaling_runs``, horizon
    ``sizes.scaling_duration``, 10 s) and vs horizon (``sizes.scaling_horizons``,
    ``sizes.scaling_horizon_runs``, 100, runs)."""

    def seconds(batch: int, duration: float) -> float:
        times, _ = _simulation_seconds(cfg, spec, art, "adaptive", batch, duration, repeats)
        return float(np.median(times))

    runs = list(sizes.scaling_runs)
    horizons = list(sizes.scaling_horizons)
    t_runs = [seconds(n, sizes.scaling_duration) for n in runs]
    t_hor = [seconds(sizes.scaling_horizon_runs, h) for h in horizons]
    return {
        "runs": runs,
        "runs_s": t_runs,
        "runs_exponent": _fit_exponent(runs, t_runs),
        "runs_exponent_large": _fit_exponent(runs[2:], t_runs[2:]),
        "horizons_s": horizons,
        "horizon_s": t_hor,
        "horizon_exponent": _fit_exponent(horizons, t_hor),
    }


def _spaced(n: int) -> str:
    """``n`` with its thousands apart: ``100 000``."""
    return f"{n:,}".replace(",", " ")


def _medians(x):
    """``x`` with every :class:`Spread` replaced by its median, at any depth."""
    if isinstance(x, Spread):
        return x.median
    if isinstance(x, dict):
        return {k: _medians(v) for k, v in x.items()}
    return x


def _figure(details: dict, path: tuple[str, ...]):
    """The figure at ``path`` of ``details`` (see :data:`FIGURES`)."""
    x = details
    for key in path:
        x = x[key]
    return _medians(x)


def run_bench(
    config_path: Path,
    repeats: int = 3,
    log: Callable[[str], None] = lambda s: None,
    *,
    smoke: bool = False,
) -> BenchReport:
    """Measure everything (see ``BenchReport``).

    Parameters
    ----------
    config_path : Path
        The config timed (its design, controllers and runs).
    repeats : int
        Repetitions per figure (the robust synthesis: one per 3, at least one).
    log : callable
        Receives one line per section.
    smoke : bool
        A smoke run (:data:`SMOKE` sizes, seconds instead of minutes): every section once
        (``repeats`` forced to 1) with tiny sizes (and no figures drawn by the compares, one
        margins axis, nothing synthesised by the kernel's children), the kernel's current
        numba cache instead of an empty one (``first_compare_s`` and ``kernel_compile_s``
        load the kernel; the details say :data:`WARM_CACHE`), no second first compare, and no
        robust synthesis (``synth_robust_s`` NaN, ``details["synth_robust"]["note"]`` says
        why).  Its figures are not measurements: ``BenchReport.smoke`` is True and the
        targets are not judged (``met`` None).  ``make test`` runs it, to check that the
        command runs.

    Returns
    -------
    BenchReport
        The figures, their spreads (``details``, with the ``sizes`` used) and the targets.
    """
    from slipbench.closedloop.engine.policy import forced
    from slipbench.experiments.obtain import ensure_gains

    sizes = SMOKE if smoke else FULL
    repeats = repeats if sizes.repeats is None else sizes.repeats
    cfg = load_config(config_path)
    prep = prepare(cfg)
    spec = prep.spec
    details: dict = {"config": str(config_path), "repeats": repeats, "sizes": asdict(sizes)}
    # this process times the kernel: compiled here when it is not cached, never the numpy loop
    with forced("compile"), tempfile.TemporaryDirectory(prefix="slipbench-bench-") as tmp:
        tmpdir = Path(tmp)
        art = ensure_gains(prep, tmpdir / "gains.h5").gains
        log("synth ...")
        details["synth"] = bench_synth(spec, repeats)
        cached = [
            _slipbench(
                "synth",
                str(Path(config_path).resolve()),
                "--out",
                str(tmpdir / "gains.h5"),
                cwd=tmpdir,
            )
            for _ in range(repeats)
        ]
        details["synth_cached_process_s"] = spread(cached)
        log("slip-estimate error tolerated ...")
        details["slip_error_tolerated_s"] = bench_slip_error(art, repeats)
        if sizes.robust_synth:
            log(f"robust synth (slip_estimate_error {ROBUST_DELTA:g}) ...")
            details["synth_robust"] = bench_synth_robust(spec, max(1, repeats // 3))
        else:
            log("robust synth: skipped (smoke run) ...")
            details["synth_robust"] = {
                **bench_synth_robust(spec, 0),
                "note": "not solved (smoke run): the robust synthesis alone takes longer "
                "than the rest of a smoke run",
            }
        log("sweep re-solve ...")
        details["sweep"] = bench_sweep(spec, designs=sizes.sweep_designs * repeats)
        log("scheduling weights ...")
        details["lambda"] = bench_lambda(
            spec, lp_calls=sizes.lp_calls * repeats, repeats=repeats, sizes=sizes
        )
        log("closed-loop throughput ...")
        details["sim_steps_per_s"] = bench_throughput(cfg, spec, art, repeats, sizes)
        details["clock"] = clk = clock()
        details["sim_cycles_per_step"] = {
            name: {b: cycles_per_step(rate.median, clk) for b, rate in table.items()}
            for name, table in details["sim_steps_per_s"].items()
        }
        details.update(
            bench_compare_processes(
                config_path,
                tmpdir / "gains.h5",
                ",".join(runnable(fast_controllers(), art)),
                tmpdir,
                repeats,
                log,
                sizes,
            )
        )
        log("scaling ...")
        details["scaling"] = bench_scaling(cfg, spec, art, repeats, sizes)
        log("compiled kernel vs numpy ...")
        details["kernel"] = bench_kernel(
            cfg, spec, art, repeats, tmpdir, Path(config_path), sizes, tmpdir / "gains.h5"
        )
        log("compiled kernel, ideal vs imperfect plant ...")
        details["kernel_imperfect"] = bench_kernel_imperfect(cfg, spec, art, repeats, sizes)
        log(f"margins with {sizes.margins_runs} runs ...")
        axes = () if sizes.margins_axes is None else ("--axes", sizes.margins_axes)
        details["margins_s"] = _slipbench(
            "margins",
            str(Path(config_path).resolve()),
            "--runs",
            str(sizes.margins_runs),
            *axes,
            "--gains",
            str(tmpdir / "gains.h5"),
            "--out",
            str(tmpdir / "margins"),
            cwd=tmpdir,
        )
        log("exported C law ...")
        details["export_c"] = bench_export_c(art, repeats, tmpdir, sizes)

    figures = {key: _figure(details, path) for key, path in FIGURES.items()}
    sims = figures["sim_steps_per_s"]
    largest = str(sizes.batch_steps[-1][0])  # 10000 in a full run
    checks = {
        "sweep_ratio": details["sweep"]["ratio"].median,
        "lambda_speedup": figures["lambda_speedup"],
        "sim_canudas_10000": sims["canudas"][largest],
        "sim_adaptive_10000": sims["adaptive"][largest],
        "compare_1000_runs_s": figures["compare_1000_runs_s"],
        "export_c_ns_per_call": figures["export_c_ns_per_call"],
        "kernel_speedup": figures["kernel_speedup"],
        "kernel_vector_width": figures["kernel_vector_width"],
        "kernel_compile_s": figures["kernel_compile_s"],
        "kernel_imperfect_ratio": figures["kernel_imperfect_ratio"],
        "margins_s": figures["margins_s"],
        "compare_100000_runs_peak_rss_mb": figures["compare_100000_runs_peak_rss_mb"],
        "compare_100000_runs_s": figures["compare_100000_runs_s"],
        "first_compare_s": figures["first_compare_s"],
        "lambda_lp_exact_us": figures["lambda_lp_exact_us"],
        "lambda_speedup_exact": figures["lambda_speedup_exact"],
        "slip_error_tolerated_s": figures["slip_error_tolerated_s"],
        "synth_robust_s": figures["synth_robust_s"],
    }

    def met(key: str, value: float) -> bool | None:
        if smoke:  # tiny sizes and a warm cache: not what the targets are set for
            return None
        rule, bound = TARGETS[key]
        return bool(value <= bound if rule == "<=" else value >= bound)

    targets = tuple(
        Target(k, v, f"{TARGETS[k][0]} {TARGETS[k][1]:g}", met(k, v)) for k, v in checks.items()
    )
    return BenchReport(figures, details, targets, smoke=smoke)


def bench(
    config: Path | str,
    repeats: int = 3,
    *,
    log: Callable[[str], None] | None = None,
    smoke: bool = False,
) -> BenchReport:
    """Benchmark synth, re-solves, scheduling, the closed loop and compare (minutes): a
    ``BenchReport`` (``.figures``, ``.details``, ``.targets``, ``.smoke``, ``.to_json()``)
    of the config ``config``; ``log(line)`` per section.  ``smoke``: every section once with
    tiny sizes and the current kernel cache (seconds; no robust synthesis): a check that it
    runs, whose figures are not measurements and whose targets are not judged (``met`` None).

    Examples
    --------
    >>> import slipbench
    >>> report = slipbench.bench("configs/paper.yaml", smoke=True)  # doctest: +SKIP
    >>> report.smoke, sorted(report.figures)[:1]  # doctest: +SKIP
    (True, ['compare_1000_runs_s'])
    """
    return run_bench(Path(config), repeats, log=log or (lambda s: None), smoke=smoke)
