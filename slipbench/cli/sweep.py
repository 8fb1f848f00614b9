"""``slipbench sweep``: synthesise (and compare) a grid of designs on Dask or serially."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from slipbench.cli.common import DEFAULT_CONFIG, ConfigArg, SetOpt, echo, progress
from slipbench.config.schema import apply_overrides, parse_config, read_yaml
from slipbench.errors import UsageError
from slipbench.io import staged_output, write_text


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
    seed: Annotated[
        int | None, typer.Option("--seed", min=0, help="Root seed (default: simulation.seed).")
    ] = None,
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
            help="Dask scheduler address (tcp://host:8786), or 'none' for serial "
            "in this process (default: a local cluster).",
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
    set_: SetOpt = None,
) -> None:
    """Sweep the design over a grid: per point synthesise and certify (and with --compare run
    the Monte Carlo compare). Writes sweep.csv (one row per point), sweep.parquet if pyarrow is
    installed, and figures. Units as in the config; mu is the certified cost bound.
    """
    from slipbench.experiments.compare import resolve_controllers
    from slipbench.experiments.sweep import (
        grid_points,
        parse_axis,
        parse_grid_file,
        point_configs,
        rows_to_csv,
    )
    from slipbench.experiments.sweep_run import plot_sweep, run_sweep

    raw = read_yaml(config)
    base_cfg = parse_config(apply_overrides(raw, set_ or ()), str(config))
    axes = [parse_axis(g) for g in grid or []]
    if grid_file is not None:
        axes += parse_grid_file(read_yaml(grid_file), str(grid_file))
    if not axes:
        msg = "no grid: give --grid KEY=SPEC (repeatable) or --grid-file"
        raise UsageError(msg)
    if scheduler is not None and scheduler != "none" and workers is not None:
        msg = "--workers sizes the local cluster; it cannot be used with --scheduler ADDRESS"
        raise UsageError(msg)
    configs = point_configs(raw, axes, set_ or ())
    points = grid_points(axes)
    cmp = None
    if compare:
        if controllers:
            names = list(resolve_controllers(base_cfg, controllers.split(",")))
        else:
            names = [n for n in base_cfg.controllers.enabled() if n != "adaptive_lp"]
        cmp = {
            "runs": runs or base_cfg.simulation.runs,
            "seed": base_cfg.simulation.seed if seed is None else seed,
            "controllers": names,
        }
    out_dir = out if out is not None else Path("out") / base_cfg.name / "sweep"
    where = (
        "serially"
        if scheduler == "none"
        else (f"on {scheduler}" if scheduler else "on a local Dask cluster")
    )
    echo(f"sweep of {len(points)} points over {', '.join(a.key for a in axes)} {where}")
    counts = {"computed": 0, "failed": 0, "cached": 0}
    with staged_output(out_dir) as stage, progress(len(points), "sweep") as step:

        def on_result(i: int, result: dict, source: str) -> None:
            counts[source] += 1
            step(
                detail=f"completed {counts['computed']}, failed {counts['failed']}, "
                f"cached {counts['cached']}"
            )

        results = run_sweep(
            configs,
            cmp,
            cache=cache,
            force=force,
            scheduler=scheduler,
            workers=workers,
            on_result=on_result,
        )
        write_text(stage / "sweep.csv", rows_to_csv(axes, points, results))
        parquet = _write_parquet(stage / "sweep.parquet", stage / "sweep.csv")
        figures = plot_sweep(stage, axes, points, results, metric)
    for values, r in zip(points, results, strict=True):
        label = ", ".join(f"{a.key}={a.label(v)}" for a, v in zip(axes, values, strict=True))
        mu = f"mu {r['mu']:.6g}" if r.get("mu") is not None else ""
        echo(
            f"  {label}: {r['status']}{' ' + mu if mu else ''}"
            f"{': ' + r['reason'] if r['reason'] else ''}{' (cached)' if r.get('cached') else ''}"
        )
    echo(
        f"points: {counts['computed']} certified now, {counts['failed']} not certified, "
        f"{counts['cached']} from the cache ({cache})"
    )
    echo(
        f"table:  {out_dir / 'sweep.csv'}"
        + (f", {out_dir / 'sweep.parquet'}" if parquet else " (sweep.parquet: install pyarrow)")
    )
    echo(f"plots:  {', '.join(str(out_dir / f.name) for f in figures)}")


def _write_parquet(path: Path, csv_path: Path) -> bool:
    try:
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq
    except ImportError:
        return False
    pq.write_table(pacsv.read_csv(csv_path), path)
    return True
