"""End to end over the CLI: `slipbench compare` and `slipbench sim`."""

from __future__ import annotations

import csv
import json
import math

import pytest

from slipbench.closedloop.metrics import METRICS
from slipbench.closedloop.traces import TRACE_COLUMNS

from ..conftest import run_cli

#: What the paper config runs: every registered controller but lmi_fixed, whose unscheduled
#: problem (40) is infeasible there (left out with a warning).
ALL = (
    "canudas",
    "canudas_nonlinear",
    "slip_compensated",
    "ltv_unicycle",
    "ltv_slip_compensated",
    "adaptive",
    "adaptive_lp",
)
FIGURES = ("xy.png", "slip.png", "errors.png", "inputs.png", "ellipsoid.png")


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_compare_paper_config_20_runs_all_controllers(workdir, capsys):
    """The acceptance run: default config, 20 runs, five controllers, finite metrics, plots."""
    rc, out, err = run_cli(capsys, "compare")
    assert rc == 0, err
    assert "synthesised artifacts/paper.h5 first" in out
    assert "| metric [unit] | " + " | ".join(ALL) + " |" in out
    assert "lmi_fixed left out: no certified unscheduled design (infeasible" in err
    d = workdir / "out" / "paper"
    rows = read_csv(d / "metrics.csv")
    assert list(rows[0]) == ["controller", "metric", "mean", "std", "ci95_low", "ci95_high", "runs"]
    assert {r["controller"] for r in rows} == set(ALL)
    assert {r["metric"] for r in rows} == set(METRICS)
    for r in rows:
        assert math.isfinite(float(r["mean"])), r
        assert r["runs"] == "20"
    assert (d / "metrics.md").read_text().strip() in out
    body = json.loads((d / "metrics.json").read_text())
    assert body["runs"] == 20
    assert set(body["controllers"]) == set(ALL)
    for fig in FIGURES:
        assert (d / fig).stat().st_size > 10_000, fig
    # second call reuses the artefact
    rc, out, _ = run_cli(capsys, "compare", "--runs", "2", "--controllers", "canudas", "--no-plots")
    assert rc == 0
    assert "synthesised" not in out


def per_run(path, runs):
    rows = read_csv(path)
    return {
        (r["controller"], r["run"]): {k: v for k, v in r.items() if k != "step_time_us"}
        for r in rows
        if int(r["run"]) < runs
    }


def test_run_i_metrics_do_not_depend_on_runs(workdir, capsys):
    args = [
        "compare",
        "--controllers",
        "slip_compensated,adaptive",
        "--no-plots",
        "--set",
        "trajectory.duration=15",
        "--seed",
        "11",
    ]
    assert run_cli(capsys, *args, "--runs", "3", "--out", "a")[0] == 0
    assert run_cli(capsys, *args, "--runs", "6", "--out", "b")[0] == 0
    a, b = per_run(workdir / "a" / "per_run.csv", 3), per_run(workdir / "b" / "per_run.csv", 3)
    assert len(a) == 6
    assert a == b


def test_sim_writes_the_trace_with_exact_columns(workdir, capsys):
    rc, out, err = run_cli(
        capsys,
        "sim",
        "configs/paper.yaml",
        "--controller",
        "adaptive",
        "--out",
        "out/one",
        "--set",
        "simulation.noise.slip_std=0",
    )
    assert rc == 0, err
    with open(workdir / "out" / "one" / "trace.csv") as f:
        header = f.readline().strip().split(",")
        n_rows = sum(1 for _ in f)
    assert header == TRACE_COLUMNS
    assert len(header) == 24  # issue 21 added v_r_motor, v_l_motor at the end
    assert header[-4:] == ["v_r", "v_l", "v_r_motor", "v_l_motor"]
    assert n_rows == 601  # samples 0..N: the last row holds the final pose, inputs NaN
    rows = read_csv(workdir / "out" / "one" / "trace.csv")
    # slip_std = 0: the estimate is the true slip (inside the box, so never clipped)
    assert all(r["i_r"] == r["i_r_est"] for r in rows[:-1])
    # the ideal plant delivers the applied speeds
    assert all((r["v_r_motor"], r["v_l_motor"]) == (r["v_r"], r["v_l"]) for r in rows)
    assert rows[-1]["u1"] == "nan"
    assert float(rows[-1]["t"]) == pytest.approx(60.0)
    for fig in FIGURES:
        assert (workdir / "out" / "one" / fig).exists()
    assert "trace:" in out


def test_a_start_outside_the_guarantee_is_said_once_and_recorded(workdir, capsys):
    args = ["compare", "--runs", "1", "--controllers", "canudas", "--no-plots"]
    rc, _, err = run_cli(capsys, *args, "--set", "simulation.initial_error=[0.5, 0.0, 0.0]")
    assert rc == 0, err
    assert err.count("slipbench: warning: ") == 1
    assert "outside Psi (design.performance_box [0.3, 0.3, 0.17])" in err
    body = json.loads((workdir / "out" / "paper" / "metrics.json").read_text())
    assert body["initial_error"]["inside_psi"] is False
    assert body["initial_error"]["value"] == [0.5, 0.0, 0.0]
    rc, _, err = run_cli(capsys, *args)
    assert rc == 0
    assert "warning" not in err
    body = json.loads((workdir / "out" / "paper" / "metrics.json").read_text())
    assert body["initial_error"]["inside_psi"] is True
    assert body["initial_error"]["inside_ellipsoid"] is True


CLIPPED = "the estimate was clipped into the design range design.slip [0.1, 0.3]"


def test_a_slip_aware_law_whose_estimate_is_mostly_clipped_is_warned_everywhere(
    workdir, capsys, monkeypatch
):
    """issue 32: the clip rule's line goes where compare's warnings go (stderr, metrics.json,
    the report), for the slip-aware controller only.  The paper plant's slip stays inside the
    design range (12 % of its estimates are clipped, by the noise at the edges), so the rule
    is tried with its threshold lowered; the physical plants are where it fires as it stands."""
    import slipbench.experiments.slip_range as slip_range

    args = ["compare", "--runs", "1", "--controllers", "canudas,slip_compensated", "--no-plots"]
    rc, _, err = run_cli(capsys, *args)
    assert rc == 0, err
    assert CLIPPED not in err
    body = json.loads((workdir / "out" / "paper" / "metrics.json").read_text())
    assert body["slip_clip_warnings"] == []
    clip = body["controllers"]["slip_compensated"]["slip_clip_fraction"]["mean"]
    assert 0.05 < clip < 0.5

    monkeypatch.setattr(slip_range, "CLIP_WARNING_FRACTION", 0.05)
    rc, _, err = run_cli(capsys, *args)
    assert rc == 0, err
    want = f"slip_compensated: {CLIPPED} in {100 * clip:.1f} % of samples; the law is biased"
    assert err.count("slipbench: warning: ") == 1  # canudas reads no slip: not warned
    assert f"slipbench: warning: {want}\n" in err
    body = json.loads((workdir / "out" / "paper" / "metrics.json").read_text())
    assert body["slip_clip_warnings"] == [want]
    assert want in (workdir / "out" / "paper" / "report.html").read_text()
    rc, _, err = run_cli(capsys, "sim", "--controller", "slip_compensated", "--out", "out/s")
    assert rc == 0, err
    assert f"slipbench: warning: slip_compensated: {CLIPPED}" in err


def test_running_out_of_memory_is_one_line_saying_how_many_runs_fit(workdir, capsys, monkeypatch):
    import slipbench.experiments.compare as cmp

    def exhausted(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(cmp, "simulate", exhausted)
    rc, _, err = run_cli(
        capsys, "compare", "--runs", "400", "--no-plots", "--controllers", "canudas"
    )
    assert rc == 2
    assert err.count("\n") == 1
    assert "out of memory: 400 runs of 600 steps with 1 controllers need about" in err
    assert "runs would fit now" in err


@pytest.mark.slow
def test_monte_carlo_on_a_local_dask_cluster_gives_the_serial_metrics(workdir, capsys, monkeypatch):
    """A real LocalCluster (2 worker processes, loopback), runs in chunks of 7."""
    import slipbench.experiments.compare as cmp

    monkeypatch.setattr(cmp, "CHUNK_RUNS", 7)  # else the first chunk (done here) takes all 30
    args = ["compare", "--runs", "30", "--no-plots", "--controllers", "canudas,adaptive_lp"]
    assert run_cli(capsys, *args, "--out", "serial")[0] == 0
    rc, out, err = run_cli(
        capsys, *args, "--out", "dask", "--scheduler", "local", "--workers", "2", "--chunk", "7"
    )
    assert rc == 0, err
    assert "simulated 30 runs x 2 controllers in" in out
    assert "runs/s" in out

    def rows(name):
        return [
            r for r in read_csv(workdir / name / "metrics.csv") if r["metric"] != "step_time_us"
        ]

    assert rows("dask") == rows("serial")
    per_run = [read_csv(workdir / n / "per_run.csv") for n in ("serial", "dask")]
    for a, b in zip(*per_run, strict=True):
        assert {k: v for k, v in a.items() if k != "step_time_us"} == {
            k: v for k, v in b.items() if k != "step_time_us"
        }


@pytest.mark.slow
def test_compare_on_the_interval_estimator_runs_every_controller_and_prints_the_share(
    workdir, capsys
):
    """Issue 33's done-when: every controller on estimated slip, the share of samples in which
    the certificate's assumption held, and the advice."""
    argv = ["compare", "configs/paper.yaml", "--set", "simulation.estimator=interval"]
    rc, out, err = run_cli(capsys, *argv, "--runs", "4", "--no-plots")
    assert rc == 0, err
    assert "| metric [unit] | " + " | ".join(ALL) + " |" in out
    assert "estimator: interval (simulation.sensors); delta(k) = interval half-width" in out
    assert "guaranteed under the sensors' error bounds" in out
    share = next(r for r in out.splitlines() if r.startswith("| slip_bound_within_tolerance"))
    assert share.count("|") == len(ALL) + 2
    assert "slip bound: its 95th percentile over 16800 samples is" in out  # 4 runs x 7 x 600
    assert "advice: --set design.slip_estimate_error=" in out
    assert "simulation.estimator" not in err  # no engine note: the kernel runs estimators too
    d = workdir / "out" / "paper"
    rows = read_csv(d / "metrics.csv")
    for r in rows:
        if r["metric"] == "slip_bound_exceeded_fraction":
            assert float(r["mean"]) == 0.0, r  # the interval's bound held in every sample
    body = json.loads((d / "metrics.json").read_text())
    assert body["estimator"]["name"] == "interval"
    assert body["estimator"]["bound_guaranteed"] is True
    assert body["estimator"]["slip_tolerance"] == pytest.approx(0.01203, abs=5e-6)
    assert body["estimator"]["advice"]["line"] in out
    page = (d / "report.html").read_text()  # the report names the estimator and the share
    assert "estimator: interval (simulation.sensors)" in page
    assert "slip_bound_within_tolerance_fraction [-]" in page
    assert "slip bound: its 95th percentile" in page


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("item", "needle"),
    [
        ("simulation.estimator_options.slip_rate=-1", "estimator_options.slip_rate: expected"),
        ("simulation.estimator_options.slip_rate=.nan", "slip_rate: expected a finite number"),
        ("simulation.estimator_options.slip_range=[1, -1]", "slip_range: expected lo < hi"),
        ("simulation.estimator_options.slip_range=oops", "estimator_options.slip_range"),
        ("simulation.estimator_options.slip_rate_std=-0.1", "slip_rate_std: expected greater"),
        ("simulation.estimator_options.rho=0.5", "estimator_options.rho: unknown key"),
        (
            "simulation.sensors.speed_source.noise_bound=null",
            "sensors.speed_source.noise_bound: expected a bound [m/s]",
        ),
    ],
)
def test_bad_estimator_options_are_refused_in_one_line_with_nothing_written(
    workdir, capsys, item, needle
):
    from .test_reliability import _check

    argv = ["compare", "configs/paper.yaml", "--runs", "2", "--no-plots"]
    argv += ["--set", "simulation.estimator=interval", "--set", item]
    _check(workdir, capsys, argv, 2, needle)
