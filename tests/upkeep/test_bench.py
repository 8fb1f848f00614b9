"""The benchmark's pure helpers, and one smoke run of ``slipbench bench`` (the full benchmark
runs in `make bench`, not here)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slipbench.upkeep.bench import _fit_exponent, clock, cycles_per_step, spread

from ..conftest import run_cli


def test_spread():
    assert spread([3.0, 1.0, 2.0]).to_json() == {"median": 2.0, "min": 1.0, "max": 3.0, "n": 3}


def test_cycles_per_robot_step_come_from_the_clock_and_the_threads(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text(
        "processor\t: 0\ncpu MHz\t\t: 2000.000\nprocessor\t: 1\ncpu MHz\t\t: 3000.000\n"
        "processor\t: 2\ncpu MHz\t\t: 2600.000\n",
        encoding="utf-8",
    )
    clk = clock(str(info))
    assert clk["mhz"] == 2600.0  # the median
    assert clk["source"].startswith(str(info))
    clk = {**clk, "threads": 2}
    assert_allclose(cycles_per_step(4e7, clk), 2600e6 * 2 / 4e7, rtol=1e-15)  # 130 cycles
    missing = clock(str(tmp_path / "none"))
    assert math.isnan(missing["mhz"])
    assert missing["source"] == "unknown"


@pytest.mark.parametrize("a", [0.5, 1.0, 2.0])
def test_fit_exponent_recovers_a_power_law(a):
    x = np.array([100, 300, 1000, 3000, 10000])
    assert _fit_exponent(x, 7.0 * x**a) == pytest.approx(a, abs=1e-12)


def test_the_kernel_load_figures_simulate_the_config_given(tmp_path, monkeypatch):
    """The child processes timed for ``kernel_compile_s`` / ``kernel_cached_load_s`` run the
    benchmark's config, not configs/paper.yaml of the source tree."""
    import subprocess
    import types

    from slipbench.upkeep import bench

    config_file = tmp_path / "robots" / "my_robot.yaml"
    calls = []

    def fake_run(args, **kw):
        calls.append((args, kw))
        return types.SimpleNamespace(stdout="4 0.25\n")

    monkeypatch.setattr(subprocess, "run", fake_run)
    work = tmp_path / "work"
    work.mkdir()
    compile_s, cached, width = bench.kernel_process_seconds(config_file, 2, work)
    assert (compile_s, cached, width) == (0.25, [0.25, 0.25], 4)
    assert len(calls) == 3
    for args, kw in calls:
        assert args[-1] == str(config_file.resolve())
        assert "sys.argv[1]" in args[-2]
        assert "paper.yaml" not in " ".join(args)
        assert kw["cwd"] == work
        assert kw["env"]["NUMBA_CACHE_DIR"] == str(work / "numba-cache")
        assert kw["env"]["SLIPBENCH_KERNEL"] == "compile"  # the compile itself, timed
    assert list(work.iterdir()) == []  # no copy of the source tree's configs


def test_the_simulation_timings_run_and_every_imperfection_is_on(
    paper_config, paper_spec, paper_gains
):
    # the timed simulations passed (P, error_max) as the metric specification, which simulate()
    # refused once it checked it against the scenario: make bench failed at its throughput figures
    from slipbench.upkeep import bench

    times, steps = bench._simulation_seconds(
        paper_config, paper_spec, paper_gains, "canudas", 3, 1.0, 1, "compiled"
    )
    assert len(times) == 1
    assert steps == 10
    on = bench.imperfect_config(paper_config)
    plant = bench.prepare(on).scenario.plant
    assert plant.input_delay == 1
    assert plant.lags
    assert plant.ramps
    assert plant.wheel_base_error != 0.0
    assert all(e != 0.0 for e in plant.wheel_radius_error)
    assert bench.TARGETS["kernel_imperfect_ratio"] == ("<=", 1.5)


def test_the_compare_processes_are_the_issue_23_commands(tmp_path, monkeypatch):
    """compare_1000_runs_s with figures, compare_100000_runs_s without, first_compare_s with a
    new kernel cache that the second, cached run reuses; wall time and peak RSS per child."""
    import os
    import subprocess
    import types

    from slipbench.upkeep import bench

    calls = []

    def fake_popen(cmd, **kw):
        calls.append((cmd, kw))
        return types.SimpleNamespace(pid=len(calls))

    monkeypatch.setattr(subprocess, "Popen", fake_popen)
    monkeypatch.setattr(
        os, "wait4", lambda pid, opt: (pid, 0, types.SimpleNamespace(ru_maxrss=2048 * pid))
    )
    config = tmp_path / "paper.yaml"
    out = bench.bench_compare_processes(config, tmp_path / "g.h5", "a,b", tmp_path, 3, print)
    assert len(calls) == 2 + 1 + 2
    for cmd, _ in calls:
        assert cmd[1:4] == ["-m", "slipbench", "compare"]
        assert cmd[4] == str(config.resolve())
        assert cmd[cmd.index("--gains") + 1] == str(tmp_path / "g.h5")
    thousand, big, first = calls[:2], calls[2], calls[3:]
    for cmd, _ in thousand:
        assert cmd[cmd.index("--runs") + 1] == "1000"
        assert "--no-plots" not in cmd
    assert big[0][big[0].index("--runs") + 1] == "100000"
    assert "--no-plots" in big[0]
    assert out["compare_100000_runs_peak_rss_mb"] == 2.0 * 3
    for _, kw in [*thousand, big]:  # the kernel, cached by the bench's own timings
        assert kw["env"]["SLIPBENCH_KERNEL"] == "compile"
    for _, kw in first:  # the default first-run policy
        assert "SLIPBENCH_KERNEL" not in kw["env"]
    caches = {kw["env"]["NUMBA_CACHE_DIR"] for _, kw in first}
    assert caches == {str(tmp_path / "numba-first")}
    assert not (tmp_path / "numba-first").exists()  # new: the first child compiles
    for cmd, _ in first:
        assert "--runs" not in cmd  # the config's own runs and controllers
        assert "--controllers" not in cmd
        assert "--no-plots" not in cmd
    assert set(out) >= {"compare_1000_runs_s", "compare_100000_runs_s", "first_compare_s"}
    assert bench.TARGETS["compare_100000_runs_s"] == ("<=", 40.0)
    assert bench.TARGETS["first_compare_s"] == ("<=", 10.0)
    assert bench.TARGETS["compare_100000_runs_peak_rss_mb"] == ("<=", 1024.0)


def test_a_smoke_run_never_empties_the_kernel_cache_nor_waits(tmp_path, monkeypatch):
    """--smoke: the first compare runs once, on the current numba cache, with its tiny sizes,
    and nothing waits for a background compile (which could be another command's)."""
    import os
    import subprocess
    import types

    from slipbench.closedloop.engine import policy
    from slipbench.upkeep import bench

    calls = []

    def fake_popen(cmd, **kw):
        calls.append((cmd, kw))
        return types.SimpleNamespace(pid=len(calls))

    def no_wait(*a, **kw):
        raise AssertionError("a smoke run waited for a background compile")

    monkeypatch.setattr(subprocess, "Popen", fake_popen)
    monkeypatch.setattr(os, "wait4", lambda pid, opt: (pid, 0, types.SimpleNamespace(ru_maxrss=1)))
    monkeypatch.setattr(policy, "wait_for_background", no_wait)
    s = bench.SMOKE
    out = bench.bench_compare_processes(
        tmp_path / "paper.yaml", tmp_path / "g.h5", "a", tmp_path, 1, print, s
    )
    assert len(calls) == 1 + 1 + 1
    (small, _), (big, _), (first, first_kw) = calls
    assert small[small.index("--runs") + 1] == str(s.compare_runs)
    assert big[big.index("--runs") + 1] == str(s.big_compare_runs)
    assert first[first.index("--runs") + 1] == str(s.first_compare_runs)
    assert first_kw["env"].get("NUMBA_CACHE_DIR") == os.environ.get("NUMBA_CACHE_DIR")
    assert "SLIPBENCH_KERNEL" not in first_kw["env"]  # still the default policy
    assert out["first_compare_cache"] == bench.WARM_CACHE
    assert math.isnan(out["first_compare_cached_s"])

    runs = []
    monkeypatch.setattr(
        subprocess, "run", lambda a, **kw: runs.append(kw) or types.SimpleNamespace(stdout="4 1\n")
    )
    bench.kernel_process_seconds(tmp_path / "paper.yaml", 1, tmp_path, empty_cache=False)
    assert [kw["env"].get("NUMBA_CACHE_DIR") for kw in runs] == [
        os.environ.get("NUMBA_CACHE_DIR")
    ] * 2


# the whole bench command end to end (~18 s quiet): second tier; its sections are unit-tested above
@pytest.mark.slow
def test_a_smoke_run_of_the_bench_command_runs_every_section(workdir, capsys):
    """``slipbench bench --smoke`` (issue 31): every section once with tiny sizes, every figure
    of the full report in bench.json, said to be a smoke run, its targets not judged."""
    from slipbench.upkeep import bench

    rc, out, err = run_cli(
        capsys, "bench", "configs/paper.yaml", "--smoke", "--json", workdir / "b.json"
    )
    assert rc == 0, err
    data = json.loads((workdir / "b.json").read_text(encoding="utf-8"))
    assert list(bench.FIGURES) == [k for k in data if k not in ("smoke", "details")]
    assert data["smoke"] is True
    assert data["details"]["repeats"] == 1
    assert data["details"]["sizes"]["compare_runs"] == bench.SMOKE.compare_runs
    targets = data["details"]["targets"]
    assert set(targets) == set(bench.TARGETS)
    assert all(t["met"] is None for t in targets.values())
    assert "targets: not judged (smoke run)" in out
    assert "MISSED" not in out
    assert data["details"]["kernel"]["cache"] == data["details"]["first_compare_cache"]
    assert data["details"]["first_compare_cache"] == bench.WARM_CACHE
    assert data["synth_robust_s"] is None  # not solved in a smoke run: NaN, null in JSON
    assert "smoke" in data["details"]["synth_robust"]["note"]
    # every section ran: a number for every other figure, a rate for every batch
    assert all(
        data[k] is not None and math.isfinite(data[k])
        for k in bench.FIGURES
        if k not in ("synth_robust_s", "sim_steps_per_s", "sim_cycles_per_step")
    )
    batches = {str(b) for b, _ in bench.SMOKE.batch_steps}
    assert set(data["sim_steps_per_s"]["canudas"]) == batches
    assert all(v > 0 for table in data["sim_steps_per_s"].values() for v in table.values())
    # cycles per robot-step from the same medians and the clock
    clk = data["details"]["clock"]
    for name, table in data["sim_cycles_per_step"].items():
        for b, cycles in table.items():
            rate = data["sim_steps_per_s"][name][b]
            assert_allclose(cycles * rate, clk["mhz"] * 1e6 * clk["threads"], rtol=1e-12)
    assert "cycles per robot-step" in out
    for section in ("compare with", "first compare", "scaling", "margins", "exported C law"):
        assert section in err


def test_the_estimator_timing_runs_each_estimator_in_the_kernel(paper_synth, monkeypatch):
    """``bench_kernel_estimator`` times the oracle, ekf and interval configs, interleaved, on
    the compiled engine, and its ratios are the pairs' oracle / estimator."""
    from slipbench.closedloop.engine import policy
    from slipbench.config import load_config
    from slipbench.design.spec import DesignSpec
    from slipbench.upkeep import bench

    from ..conftest import PAPER_YAML

    monkeypatch.setenv(policy.ENV, "compile")
    cfg = load_config(PAPER_YAML)
    assert bench.estimator_config(cfg, "ekf").simulation.estimator == "ekf"
    seen = []
    real = bench._simulation_seconds

    def spy(c, *args):
        times, steps = real(c, *args)
        seen.append((c.simulation.estimator, args[-1], times[0]))
        return times, steps

    monkeypatch.setattr(bench, "_simulation_seconds", spy)
    spec = DesignSpec.from_config(cfg)
    out = bench.bench_kernel_estimator(cfg, spec, paper_synth, 2, bench.SMOKE)
    assert [s[:2] for s in seen] == [(e, "compiled") for e in ("oracle", "ekf", "interval")] * 2
    for i, name in ((1, "ekf"), (2, "interval")):  # each pair: estimator time / oracle time
        pairs = [seen[3 * r + i][2] / seen[3 * r][2] for r in range(2)]
        assert out[f"{name}_ratio"].median == pytest.approx(np.median(pairs), rel=1e-12)
