"""``slipbench compare`` and ``slipbench sim``: the closed loop against the baselines."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from slipbench.cli.common import DEFAULT_CONFIG, ConfigArg, SetOpt, echo, progress
from slipbench.closedloop.simulate import build_scenario
from slipbench.config.schema import CONTROLLER_NAMES, Config, config_sha256, load_config
from slipbench.design.spec import DesignSpec
from slipbench.experiments.compare import resolve_controllers, run_compare
from slipbench.experiments.gains import ensure_gains, load_gains
from slipbench.io import staged_output, write_text
from slipbench.report.figures import (
    metrics_csv,
    metrics_json,
    metrics_markdown,
    per_run_csv,
    plot_all,
    write_trace_csv,
)

GainsOpt = Annotated[
    Path | None,
    typer.Option(
        "--gains",
        help="Use this artefact (its config hash must match the config) "
        "instead of artifacts/<name>.h5.",
    ),
]
SeedOpt = Annotated[
    int | None, typer.Option("--seed", min=0, help="Root seed (default: simulation.seed).")
]
NoPlotsOpt = Annotated[bool, typer.Option("--no-plots", help="Skip the PNG figures.")]


def obtain_gains(cfg: Config, gains: Path | None):
    """The artefact for ``cfg``: the given one (checked), or artifacts/<name>.h5 (synthesised
    first if it is missing or stale)."""
    if gains is not None:
        return load_gains(cfg, gains)
    outcome = ensure_gains(cfg)
    if outcome.action == "solved":
        echo(
            f"synthesised {outcome.artifact.path} first ({outcome.reason}); "
            f"mu = {outcome.artifact.mu:.6g}, certificate passed"
        )
    return outcome.artifact


def _prepare(cfg: Config, names):
    """Every input check that needs no file, before anything is written or solved."""
    spec = DesignSpec.from_config(cfg)
    controllers = resolve_controllers(cfg, names)
    return spec, controllers, build_scenario(cfg, spec)


def _simulate(cfg: Config, spec, art, controllers, scenario, runs: int, seed: int):
    with progress(scenario.steps * len(controllers), "simulating") as step:
        return run_compare(
            cfg,
            spec,
            art,
            controllers,
            runs,
            seed,
            scenario=scenario,
            on_step=lambda name, k: step(description=name),
        )


def _report(md: str, first: str, figures: list[Path], out_dir: Path) -> None:
    """Print the metrics table and where the results are."""
    echo(md.rstrip())
    echo()
    echo(first)
    if figures:
        echo(f"plots:  {', '.join(str(out_dir / f.name) for f in figures)}")


def _write_tables(out: Path, cfg: Config, art, result, title: str) -> str:
    md = metrics_markdown(result.summaries, title)
    meta = {
        "config": cfg.name,
        "runs": result.runs,
        "seed": result.seed,
        "config_sha256": config_sha256(cfg),
        "artifact": {
            "path": str(art.path),
            "mu": art.mu,
            "status": art.status,
            "certificate_passed": bool(art.recheck.passed) if art.recheck else None,
        },
    }
    write_text(out / "metrics.csv", metrics_csv(result.summaries))
    write_text(out / "metrics.md", md)
    write_text(out / "metrics.json", metrics_json(result.summaries, meta))
    write_text(out / "per_run.csv", per_run_csv(result.per_run))
    return md


def _plots(out: Path, spec, art, result) -> list[Path]:
    return plot_all(
        out,
        result.traces,
        P=art.P,
        error_max=spec.error_max,
        performance_box=spec.performance_box,
        slip_bounds=spec.slip_bounds,
        max_wheel_speed=spec.max_wheel_speed,
    )


def compare(
    config: ConfigArg = DEFAULT_CONFIG,
    runs: Annotated[
        int | None,
        typer.Option("--runs", min=1, help="Monte Carlo runs (default: simulation.runs)."),
    ] = None,
    seed: SeedOpt = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="Output directory (default: out/<name>).")
    ] = None,
    controllers: Annotated[
        str | None,
        typer.Option(
            "--controllers",
            help=f"Comma-separated subset of {', '.join(CONTROLLER_NAMES)} "
            "(default: the config's controllers section).",
        ),
    ] = None,
    gains: GainsOpt = None,
    no_plots: NoPlotsOpt = False,
    set_: SetOpt = None,
) -> None:
    """Run every controller on the same noisy Monte Carlo runs; print and write the metrics.

    Errors are in m and rad, wheel speeds in m/s, times in s. Writes metrics.csv/.md/.json,
    per_run.csv and PNG figures to --out. Numbers are simulation estimates (mean and 95 %
    interval over runs), not certified bounds.
    """
    cfg = load_config(config, set_ or ())
    names = controllers.split(",") if controllers else None
    n_runs = runs if runs is not None else cfg.simulation.runs
    n_seed = seed if seed is not None else cfg.simulation.seed
    spec, ctrls, scenario = _prepare(cfg, names)
    out_dir = out if out is not None else Path("out") / cfg.name
    with staged_output(out_dir) as stage:  # fails here, before any solve, if --out is unwritable
        art = obtain_gains(cfg, gains)
        result = _simulate(cfg, spec, art, ctrls, scenario, n_runs, n_seed)
        title = f"{cfg.name}: {n_runs} runs, seed {n_seed}, mu = {art.mu:.6g}"
        md = _write_tables(stage, cfg, art, result, title)
        figures = [] if no_plots else _plots(stage, spec, art, result)
    _report(
        md,
        f"tables: {out_dir / 'metrics.md'}, metrics.csv, metrics.json, per_run.csv",
        figures,
        out_dir,
    )


def sim(
    config: ConfigArg = DEFAULT_CONFIG,
    controller: Annotated[
        str, typer.Option("--controller", help=f"One of {', '.join(CONTROLLER_NAMES)}.")
    ] = "adaptive",
    seed: SeedOpt = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Output directory (default: out/<name>/sim-<controller>)."),
    ] = None,
    gains: GainsOpt = None,
    no_plots: NoPlotsOpt = False,
    set_: SetOpt = None,
) -> None:
    """Simulate one run of one controller; write trace.csv (one row per sample) and figures.

    trace.csv columns: t [s], true pose x, y [m], theta [rad], reference pose, error e from the
    measured pose, reference wheel speeds [m/s], true and estimated slip, virtual inputs u1
    [m/s], u2 [rad/s], commanded (before saturation) and applied wheel speeds [m/s].
    """
    cfg = load_config(config, set_ or ())
    n_seed = seed if seed is not None else cfg.simulation.seed
    spec, ctrls, scenario = _prepare(cfg, [controller])
    out_dir = out if out is not None else Path("out") / cfg.name / f"sim-{controller}"
    with staged_output(out_dir) as stage:
        art = obtain_gains(cfg, gains)
        result = _simulate(cfg, spec, art, ctrls, scenario, 1, n_seed)
        tr = result.traces[controller]
        write_trace_csv(stage / "trace.csv", tr)
        md = _write_tables(
            stage, cfg, art, result, f"{cfg.name}: {controller}, run 0 of seed {n_seed}"
        )
        figures = [] if no_plots else _plots(stage, spec, art, result)
    _report(md, f"trace:  {out_dir / 'trace.csv'} ({tr.steps} rows)", figures, out_dir)
