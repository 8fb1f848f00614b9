"""``slipbench sweep``: synthesise (and compare) a grid of designs on Dask or serially."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli.common import (
    DEFAULT_CONFIG,
    ConfigArg,
    HtmlOpt,
    SeedOpt,
    SetOpt,
    command_line,
    echo,
    progress,
    warn,
)
from slipbench.io import staged_output


def sweep(
    config: ConfigArg = DEFAULT_CONFIG,
    grid: Annotated[
        list[str] | None,
        typer.Option(
            "--grid",
            metavar="KEY=SPEC",
            help="A grid axis: dotted.key=start:stop:step (stop "
            "included) or dotted.key=v1,v2,... (YAML values; an integer component indexes a list, "
            "e.g. design.slip.1=0.2:0.45:0.05 or design.R=[1,1],[10,10]). Repeatable; the grid "
            "is the cartesian product.",
        ),
    ] = None,
    grid_file: Annotated[
        Path | None,
        typer.Option("--grid-file", help="YAML file {grid: {key: 'start:stop:step' | [values]}}."),
    ] = None,
    compare: Annotated[
        bool,
        typer.Option(
            "--compare", help="Also run the Monte Carlo compare on every certified point."
        ),
    ] = False,
    runs: Annotated[
        int | None,
        typer.Option(
            "--runs", min=1, help="Runs per point with --compare (default: simulation.runs)."
        ),
    ] = None,
    seed: SeedOpt = None,
    controllers: Annotated[
        str | None,
        typer.Option(
            "--controllers",
            help="Controllers for --compare (default: the config's, without the slow adaptive_lp).",
        ),
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="Output directory (default: out/<name>/sweep).")
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            help="Where the points run: 'local' (a new local Dask cluster, the default), a "
            "scheduler address (tcp://host:8786), or 'none' (serially in this process).",
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers", min=1, help="Workers of the local cluster (default: one per core)."
        ),
    ] = None,
    cache: Annotated[Path, typer.Option("--cache", help="Per-point result cache.")] = Path(
        "artifacts/sweeps"
    ),
    force: Annotated[bool, typer.Option("--force", help="Recompute cached points.")] = False,
    metric: Annotated[
        str,
        typer.Option(
            "--metric",
            help="What the sweep figure shows: mu, a certificate column, or controller.metric.",
        ),
    ] = "mu",
    no_html: HtmlOpt = False,
    set_: SetOpt = None,
) -> None:
    """Sweep the design over a grid: per point synthesise and certify (and with --compare run
    the Monte Carlo compare). Writes sweep.csv (one row per point), sweep.parquet if pyarrow is
    installed, and figures. Units as in the config; mu is the certified cost bound.
    """
    axes = api.parse_grid(grid or [], grid_file)
    executor = api.Executor.of(scheduler, workers, command="sweep")  # checked before any work
    warn(*executor.warnings)
    base_cfg = api.load_config(config, set_)
    n_points = math.prod(len(a.values) for a in axes)
    out_dir = out if out is not None else Path("out") / base_cfg.name / "sweep"
    echo(f"sweep of {n_points} points over {', '.join(a.key for a in axes)} {executor.description}")
    counts = {"computed": 0, "failed": 0, "cached": 0}
    with staged_output(out_dir) as stage, progress(n_points, "sweep") as step:

        def on_result(i: int, result, source: str) -> None:
            counts[source] += 1
            step(
                detail=f"completed {counts['computed']}, failed {counts['failed']}, "
                f"cached {counts['cached']}"
            )

        result = api.sweep(
            base_cfg,
            axes,
            compare=compare,
            mc=api.MonteCarlo.of(base_cfg, runs, seed),
            controllers=controllers,
            executor=executor,
            cache=cache,
            force=force,
            on_result=on_result,
            metric=metric,
        )
        written = result.write(stage, metric=metric, report=None if no_html else command_line())
    for label, r in zip(result.labels(), result.results, strict=True):
        mu = f" mu {r.mu:.6g}" if r.mu is not None else ""
        reason = f": {r.reason}" if r.reason else ""
        echo(f"  {label}: {r.status.value}{mu}{reason}{' (cached)' if r.cached else ''}")
    echo(
        f"points: {counts['computed']} certified now, {counts['failed']} not certified, "
        f"{counts['cached']} from the cache ({cache})"
    )
    parquet = any(p.name == "sweep.parquet" for p in written)
    echo(
        f"table:  {out_dir / 'sweep.csv'}"
        + (f", {out_dir / 'sweep.parquet'}" if parquet else " (sweep.parquet: install pyarrow)")
    )
    for verdict in result.verdicts:
        echo(f"verdict: {verdict.line()}")
    figures = [p for p in written if p.suffix == ".png"]
    echo(f"plots:  {', '.join(str(out_dir / f.name) for f in figures)}")
    if not no_html:
        echo(f"report: {out_dir / 'report.html'} (one file; open it in a browser)")
