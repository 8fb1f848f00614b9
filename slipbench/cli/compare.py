"""``slipbench compare`` and ``slipbench sim``: the closed loop against the baselines."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli import common
from slipbench.cli.common import (
    DEFAULT_CONFIG,
    ConfigArg,
    HtmlOpt,
    JsonOpt,
    SeedOpt,
    SetOpt,
    command_line,
    controller_list,
    echo,
    progress,
)
from slipbench.cli.score import log_topic_map
from slipbench.errors import UsageError
from slipbench.io import json_text, staged_output, stdout_to_stderr

GainsOpt = Annotated[
    Path | None,
    typer.Option(
        "--gains",
        help="Use this artefact (its config hash must match the config) "
        "instead of artifacts/<name>.h5.",
    ),
]
NoPlotsOpt = Annotated[bool, typer.Option("--no-plots", help="Skip the PNG figures.")]
BagOpt = Annotated[
    Path | None,
    typer.Option(
        "--bag",
        help="Also write the runs as a ROS 2 bag (rosbag2, for Foxglove, PlotJuggler, ros2 bag "
        "play): a directory holding metadata.yaml and one storage file named after it; "
        "OUT.mcap (or OUT.db3) names the directory OUT, so --bag out/run.mcap writes "
        "out/run/run.mcap. Topics /<controller>/odom, wheel_cmd, slip_estimate, slip, error "
        "(further runs under /<controller>/run<k>/), /reference/odom, /reference/path, /tf, "
        "/metadata; stamps are simulated time. An existing bag is refused unless --force.",
    ),
]
BagStorageOpt = Annotated[
    str | None,
    typer.Option(
        "--bag-storage",
        help="Storage of --bag: mcap (default) or sqlite3 (.db3); a .db3 --bag implies sqlite3.",
    ),
]
ForceOpt = Annotated[
    bool, typer.Option("--force", help="Replace an existing --bag (a rosbag2 directory).")
]


def _apart(out_dir: Path, bag: Path, bag_dir: Path) -> None:
    """Refuse, before any work, a ``--bag`` directory that is ``--out`` or holds it (``--out D
    --bag D.mcap``: the bag would find its place taken by the outputs only after the whole
    simulation)."""
    import os

    out_abs, bag_abs = Path(os.path.abspath(out_dir)), Path(os.path.abspath(bag_dir))
    if out_abs == bag_abs or bag_abs in out_abs.parents:
        what = "is" if out_abs == bag_abs else "holds"
        msg = (
            f"--bag {bag} names the directory {bag_dir}, which {what} the output directory "
            f"--out {out_dir}; name them apart (e.g. --bag {out_dir / 'bag.mcap'})"
        )
        raise UsageError(msg)


def _run(
    cfg,
    source,
    gains,
    runs,
    seed,
    names,
    out_dir: Path,
    no_plots: bool,
    trace: bool,
    executor: dict | None = None,
    *,
    include_log: Path | None = None,
    log_label: str | None = None,
    log_topics: dict[str, str] | None = None,
    html: bool = True,
    json_out: bool = False,
    bag: Path | None = None,
    bag_storage: str | None = None,
    force: bool = False,
):
    """Prepare (every check that needs no file), stage the outputs, run, write; print.

    With figures, their worker processes are started first (they import matplotlib while this
    one simulates) and draw them while the tables are written.
    """
    import time
    from contextlib import nullcontext

    common.QUIET_STDOUT = json_out
    with api.figure_pool() if not no_plots else nullcontext() as pool:
        prep = api.prepare(cfg, names, source=str(source))  # bad input fails here, before any write
        if bag is not None:  # an existing or misnamed bag fails here too
            bag_dir, bag_storage = api.bag_target(bag, bag_storage, force=force, config=cfg)
            _apart(out_dir, bag, bag_dir)
        elif bag_storage is not None or force:
            msg = f"{'--bag-storage' if bag_storage is not None else '--force'} needs --bag"
            raise UsageError(msg)
        n_runs = cfg.simulation.runs if runs is None else runs
        # fails here, before any solve, if --out is unwritable
        with staged_output(out_dir) as stage:
            steps = prep.scenario.steps * len(prep.controllers)
            # with --json, a verbose solver's log (a solve for the gains) goes to stderr
            with progress(steps, "simulating") as step, stdout_to_stderr(json_out):
                t0 = time.perf_counter()
                result = api.compare(
                    prep,
                    gains,
                    runs=n_runs,
                    seed=seed,
                    on_step=lambda name, k: step(description=name),
                    include_log=include_log,
                    log_label=log_label,
                    log_topics=log_topics,
                    # run 0 draws the figures and is trace.csv; a bag holds the first KEEP_TRACES
                    keep=1 if bag is None else api.KEEP_TRACES,
                    bands=not no_plots,
                    **(executor or {}),
                )
                elapsed = time.perf_counter() - t0
            title = None
            if trace:
                name = next(iter(result.traces))
                result.traces[name].write_csv(stage / "trace.csv")
                title = f"{cfg.name}: {name}, run 0 of seed {result.seed}"
            written = result.write(stage, plots=not no_plots, title=title, pool=pool)
            if html:
                figures = [p for p in written if p.suffix == ".png"]
                written.append(api.write_report(result, stage, figures, command_line()))
            if bag is not None:  # inside the stage: a failed bag publishes nothing
                t_bag = time.perf_counter()
                bag_dir = result.write_bag(bag_dir, storage=bag_storage, force=force)
                bag_s = time.perf_counter() - t_bag
        if result.gains_note:
            echo(result.gains_note)
        for note in prep.notes:  # what reading a recorded reference assumed
            typer.echo(f"slipbench: warning: {note}", err=True)
        warning = result.initial_error_warning()
        if warning:
            typer.echo(f"slipbench: warning: {warning}", err=True)
        for name, why in result.left_out.items():
            typer.echo(f"slipbench: warning: {name} left out: {why}", err=True)
        for warning in (*result.clip_warnings(), *result.log_warnings):
            typer.echo(f"slipbench: warning: {warning}", err=True)
        echo(result.table(title).rstrip())
        echo()
        n_ctrl = len(result.summaries) - len(result.logs)
        echo(
            f"simulated {n_runs} runs x {n_ctrl} controllers in {elapsed:.2f} s "
            f"({n_runs / max(elapsed, 1e-9):.4g} runs/s, gains included)"
        )
        if trace:
            echo(f"trace:  {out_dir / 'trace.csv'} ({prep.scenario.steps + 1} rows, samples 0..N)")
        else:
            echo(f"tables: {out_dir / 'metrics.md'}, metrics.csv, metrics.json, per_run.csv")
        figures = [p for p in written if p.suffix == ".png"]
        if figures:
            echo(f"plots:  {', '.join(str(out_dir / f.name) for f in figures)}")
        if html:
            echo(f"report: {out_dir / 'report.html'} (one file; open it in a browser)")
        if bag is not None:
            size = sum(f.stat().st_size for f in bag_dir.iterdir())
            echo(
                f"bag:    {bag_dir}/ (rosbag2, {bag_storage}, {size / 1e6:.3g} MB, "
                f"written in {bag_s:.2f} s; open {bag_dir}/{bag_dir.name}"
                f"{'.mcap' if bag_storage == 'mcap' else '.db3'} in Foxglove, or ros2 bag play)"
            )
        if json_out:
            import json

            body = json.loads(api.metrics_json(result))
            body["out"] = str(out_dir)
            if bag is not None:
                body["bag"] = str(bag_dir)
            typer.echo(json_text(body))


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
            help=f"Comma-separated subset of {', '.join(api.controller_names())} "
            "(default: the config's controllers section).",
        ),
    ] = None,
    gains: GainsOpt = None,
    no_plots: NoPlotsOpt = False,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            help="Run the Monte Carlo on Dask: 'local' (a new local cluster), a scheduler "
            "address (tcp://host:8786), or 'none' (in this process, the default).",
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", min=1, help="Workers of the local cluster (default: cores)."),
    ] = None,
    chunk: Annotated[
        int | None,
        typer.Option("--chunk", min=1, help="Runs per Dask task (default: runs / (4 workers))."),
    ] = None,
    include_log: Annotated[
        Path | None,
        typer.Option(
            "--include-log",
            help="A recorded run (trace.csv layout, or a ROS 2 bag: see `slipbench score`) "
            "shown as one more column next to the simulated controllers.",
        ),
    ] = None,
    log_topic: Annotated[
        list[str] | None,
        typer.Option(
            "--log-topic",
            help="ROLE=TOPIC, repeatable: a bag log's topics as `slipbench score` takes them "
            "(roles pose, reference, cmd, slip, slip_estimate; default /odom, the config's "
            "trajectory, /cmd_vel if present).",
        ),
    ] = None,
    log_label: Annotated[
        str | None,
        typer.Option("--log-label", help="Column name of --include-log (default: file stem)."),
    ] = None,
    no_html: HtmlOpt = False,
    json_out: JsonOpt = False,
    bag: BagOpt = None,
    bag_storage: BagStorageOpt = None,
    force: ForceOpt = False,
    set_: SetOpt = None,
) -> None:
    """Run every controller on the same noisy Monte Carlo runs; print and write the metrics.

    Errors are in m and rad, wheel speeds in m/s, times in s. Writes metrics.csv/.md/.json,
    per_run.csv, PNG figures and report.html to --out; with --bag, the first 20 runs of every
    controller as a ROS 2 bag. Numbers are simulation estimates (mean and 95 % interval over
    runs), not certified bounds.
    """
    cfg = api.load_config(config, set_)
    out_dir = out if out is not None else Path("out") / cfg.name
    names = controller_list(controllers)
    topics = log_topic_map(log_topic)
    if include_log is None and (log_topic or log_label is not None):
        option = "--log-topic" if log_topic else "--log-label"
        msg = f"{option} is for a recorded run: it needs --include-log"
        raise UsageError(msg)
    # the options checked (an address connected to) before any work
    for warning in api.scheduler_warnings(scheduler, workers, chunk, "compare"):
        typer.echo(f"slipbench: warning: {warning}", err=True)
    executor = {"scheduler": scheduler, "workers": workers, "chunk": chunk}
    _run(
        cfg,
        config,
        gains,
        runs,
        seed,
        names,
        out_dir,
        no_plots,
        trace=False,
        executor=executor,
        include_log=include_log,
        log_label=log_label,
        log_topics=topics,
        html=not no_html,
        json_out=json_out,
        bag=bag,
        bag_storage=bag_storage,
        force=force,
    )


def sim(
    config: ConfigArg = DEFAULT_CONFIG,
    controller: Annotated[
        str, typer.Option("--controller", help=f"One of {', '.join(api.controller_names())}.")
    ] = "adaptive",
    seed: SeedOpt = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Output directory (default: out/<name>/sim-<controller>)."),
    ] = None,
    gains: GainsOpt = None,
    no_plots: NoPlotsOpt = False,
    no_html: HtmlOpt = False,
    bag: BagOpt = None,
    bag_storage: BagStorageOpt = None,
    force: ForceOpt = False,
    set_: SetOpt = None,
) -> None:
    """Simulate one run of one controller; write trace.csv (one row per sample) and figures.

    trace.csv columns: t [s], true pose x, y [m], theta [rad], reference pose, error e from the
    measured pose, reference wheel speeds [m/s], true and estimated slip, virtual inputs u1
    [m/s], u2 [rad/s], commanded (the law's, before delay, ramp and saturation) and applied
    wheel speeds [m/s], and the rim speeds delivered at the end of each sample [m/s] (after the
    radius error and the motor lag of robot.motor_time_constant; the applied ones in the ideal
    plant). On a physical plant (simulation.plant: mujoco) the slip columns hold the measured
    slip, and a last column lateral_skid [m/s]. With --bag, the run also as a ROS 2 bag (the
    same samples as trace.csv).
    """
    cfg = api.load_config(config, set_)
    out_dir = out if out is not None else Path("out") / cfg.name / f"sim-{controller}"
    _run(
        cfg,
        config,
        gains,
        1,
        seed,
        [controller],
        out_dir,
        no_plots,
        trace=True,
        html=not no_html,
        bag=bag,
        bag_storage=bag_storage,
        force=force,
    )
