"""``slipbench margins``: how much delay, motor lag, ramp and model error each controller
survives."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli import common
from slipbench.cli.common import DEFAULT_CONFIG, ConfigArg, HtmlOpt, JsonOpt, SeedOpt, SetOpt, echo
from slipbench.io import json_text, staged_output, stdout_to_stderr

_AXES = ",".join(api.MARGIN_AXES)


def margins(
    config: ConfigArg = DEFAULT_CONFIG,
    controllers: Annotated[
        str | None,
        typer.Option(
            "--controllers",
            help=f"Comma-separated subset of {', '.join(api.controller_names())} "
            "(default: the config's controllers section, without slow ones).",
        ),
    ] = None,
    runs: Annotated[
        int | None,
        typer.Option(
            "--runs", min=1, help="Monte Carlo runs per evaluation (default: simulation.runs)."
        ),
    ] = None,
    seed: SeedOpt = None,
    axes: Annotated[
        str,
        typer.Option(
            "--axes",
            help="Comma-separated axes: delay (robot.input_delay, samples), lag "
            "(robot.motor_time_constant, s), accel (robot.max_wheel_accel, m/s^2: the margin is "
            "the SMALLEST passing limit), wheel_base and wheel_radius (simulation.model_error, "
            "relative: both signs must pass).",
        ),
    ] = _AXES,
    criterion: Annotated[
        str,
        typer.Option(
            "--criterion",
            help="What passes, besides 'no run diverges': METRIC<=Kx (the mean over the runs at "
            "most K times the controller's ideal-plant value) or METRIC<=V (absolute, in the "
            "metric's unit); METRIC a closed-loop metric of compare, not diverged_fraction and "
            "not the wall time step_time_us (it depends on the machine's load).",
        ),
    ] = api.MARGIN_CRITERION,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Output directory (default: out/<name>/margins)."),
    ] = None,
    gains: Annotated[
        Path | None,
        typer.Option("--gains", help="Use this artefact instead of artifacts/<name>.h5."),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            help="Where the simulations run: 'none' (in this process, the default), 'local' (a "
            "new local Dask cluster) or a scheduler address (tcp://host:8786).",
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", min=1, help="Workers of the local cluster (default: cores)."),
    ] = None,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Skip the PNG figures.")] = False,
    no_html: HtmlOpt = False,
    json_out: JsonOpt = False,
    set_: SetOpt = None,
) -> None:
    """Per controller and axis (the others ideal), the most severe plant imperfection at which no
    run diverges and the criterion holds: a coarse scan, then bisection, on the same noise for
    every controller.

    Writes margins.csv/.md/.json, margins_<axis>.png (the metric against the axis value, the
    margins marked) and report.html to --out. Simulation estimates: the certificate covers the
    ideal plant only.
    """
    common.QUIET_STDOUT = json_out
    cfg = api.load_config(config, set_)
    out_dir = out if out is not None else Path("out") / cfg.name / "margins"
    names = common.controller_list(controllers)
    executor = api.Executor.of(scheduler, workers, command="margins")  # probed once, here
    common.warn(*executor.warnings)
    t0 = time.perf_counter()
    with staged_output(out_dir) as stage:  # an unwritable --out fails here, before any solve
        with stdout_to_stderr(json_out):  # with --json, a verbose solver's log to stderr
            result = api.margins(
                cfg,
                gains,
                controllers=names,
                mc=api.MonteCarlo.of(cfg, runs, seed),
                axes=axes,
                criterion=criterion,
                executor=executor,
            )
        written = result.write(
            stage, plots=not no_plots, report=None if no_html else common.command_line()
        )
    elapsed = time.perf_counter() - t0
    if result.gains_note:
        echo(result.gains_note)
    common.warn(*(f"{name} left out: {why}" for name, why in result.left_out.items()))
    echo(result.table().rstrip())
    echo()
    n_eval = len(result.evaluations)
    echo(
        f"{n_eval} evaluations x {result.runs} runs in {result.elapsed_s:.1f} s "
        f"({elapsed:.1f} s with the files)"
    )
    echo(f"tables: {out_dir / 'margins.md'}, margins.csv, margins.json")
    common.echo_files(out_dir, written, not no_html)
    if json_out:
        typer.echo(json_text({**result.to_json(), "out": str(out_dir)}))
