"""``slipbench compare`` and ``slipbench sim``: the closed loop against the baselines."""

from __future__ import annotations

from dataclasses import dataclass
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
        "(and lateral_skid on a physical plant; further runs under /<controller>/run<k>/), "
        "/reference/odom, /reference/path, /tf, "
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


@dataclass(frozen=True)
class _Outputs:
    """What a compare or sim writes and prints (its options checked when it is made)."""

    out_dir: Path
    plots: bool
    html: bool
    json: bool = False
    trace: bool = False
    bag: api.BagOutput | None = None

    @classmethod
    def of(
        cls,
        cfg,
        out_dir: Path,
        *,
        no_plots: bool,
        no_html: bool,
        bag: Path | None = None,
        bag_storage: str | None = None,
        force: bool = False,
        **flags: bool,
    ) -> _Outputs:
        """The outputs of these options (``flags``: ``json``, ``trace``); an existing or
        misnamed ``--bag``, or one in the place of ``--out``, fails here, before any work."""
        target = None
        if bag is not None:
            target = api.BagOutput.of(bag, bag_storage, force=force, config=cfg)
            _apart(out_dir, bag, target.path)
        elif bag_storage is not None or force:
            msg = f"{'--bag-storage' if bag_storage is not None else '--force'} needs --bag"
            raise UsageError(msg)
        return cls(out_dir, not no_plots, not no_html, bag=target, **flags)


def _run(cfg, source, names, gains, out: _Outputs, *, mc, executor=None, log=None) -> None:
    """Prepare ``cfg`` (read from ``source``) with the controllers ``names`` (every check that
    needs no file), stage the outputs, make the one compare of the requests, write; print.

    With figures, their worker processes are started first (they import matplotlib while this
    one simulates) and draw them while the tables are written.
    """
    import time
    from contextlib import nullcontext

    common.QUIET_STDOUT = out.json
    with api.figure_pool() if out.plots else nullcontext() as pool:
        prep = api.prepare(cfg, names, source=str(source))  # bad input fails here, before any write
        # run 0 draws the figures and is trace.csv; a bag holds the first KEEP_TRACES runs, and
        # so many give a slip estimator's advice
        many = out.bag is not None or prep.scenario.estimator is not None
        record = api.Record(traces=api.KEEP_TRACES if many else 1, bands=out.plots)
        # fails here, before any solve, if --out is unwritable
        with staged_output(out.out_dir) as stage:
            steps = prep.scenario.steps * len(prep.controllers)
            # with --json, a verbose solver's log (a solve for the gains) goes to stderr
            with progress(steps, "simulating") as step, stdout_to_stderr(out.json):
                t0 = time.perf_counter()
                result = api.compare(
                    prep,
                    gains,
                    mc=mc,
                    record=record,
                    executor=executor,
                    log=log,
                    on_step=lambda name, k: step(description=name),
                )
                elapsed = time.perf_counter() - t0
            title = None
            if out.trace:
                name = next(iter(result.traces))
                result.traces[name].write_csv(stage / "trace.csv")
                title = f"{cfg.name}: {name}, run 0 of seed {result.seed}"
            report = command_line() if out.html else None
            written = result.write(stage, plots=out.plots, title=title, pool=pool, report=report)
            if out.bag is not None:  # inside the stage: a failed bag publishes nothing
                t_bag = time.perf_counter()
                bag_dir = result.write_bag(out.bag)
                bag_s = time.perf_counter() - t_bag
    _print(result, prep, out, written, title, elapsed)
    if out.bag is not None:
        size = sum(f.stat().st_size for f in bag_dir.iterdir())
        storage = out.bag.storage
        echo(
            f"bag:    {bag_dir}/ (rosbag2, {storage}, {size / 1e6:.3g} MB, "
            f"written in {bag_s:.2f} s; open {bag_dir}/{bag_dir.name}"
            f"{'.mcap' if storage == 'mcap' else '.db3'} in Foxglove, or ros2 bag play)"
        )
    if out.json:
        body = result.to_json()
        body["out"] = str(out.out_dir)
        if out.bag is not None:
            body["bag"] = str(bag_dir)
        typer.echo(json_text(body))


def _print(result, prep, out: _Outputs, written, title, elapsed: float) -> None:
    """The notes and warnings of a compare, its table, and where its files are."""
    if result.gains_note:
        echo(result.gains_note)
    warnings = list(prep.notes)  # what reading a recorded reference assumed
    warnings += [w for w in (result.initial_error_warning(),) if w]
    warnings += [f"{name} left out: {why}" for name, why in result.left_out.items()]
    common.warn(*warnings, *result.clip_warnings(), *result.log_warnings)
    echo(result.table(title).rstrip())
    echo()
    advice = result.bound_advice()
    if advice is not None:
        echo(advice.line())
    n_ctrl = len(result.summaries) - len(result.logs)
    echo(
        f"simulated {result.runs} runs x {n_ctrl} controllers in {elapsed:.2f} s "
        f"({result.runs / max(elapsed, 1e-9):.4g} runs/s, gains included)"
    )
    out_dir = out.out_dir
    if out.trace:
        echo(f"trace:  {out_dir / 'trace.csv'} ({prep.scenario.steps + 1} rows, samples 0..N)")
    else:
        echo(f"tables: {out_dir / 'metrics.md'}, metrics.csv, metrics.json, per_run.csv")
    common.echo_files(out_dir, written, out.html)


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
            "(roles pose, reference, cmd, slip, slip_estimate, lateral_skid, joint_state, imu, "
            "speed; default /odom, the config's trajectory, /cmd_vel if present).",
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
    log = api.LogInput.of(include_log, log_label, log_topic_map(log_topic))
    # the options checked (an address connected to, once) before any work
    executor = api.Executor.of(scheduler, workers, chunk, command="compare")
    common.warn(*executor.warnings)
    bag_options = {"bag": bag, "bag_storage": bag_storage, "force": force}
    outputs = _Outputs.of(
        cfg, out_dir, no_plots=no_plots, no_html=no_html, json=json_out, **bag_options
    )
    mc = api.MonteCarlo.of(cfg, runs, seed)
    _run(cfg, config, names, gains, outputs, mc=mc, executor=executor, log=log)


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
    bag_options = {"bag": bag, "bag_storage": bag_storage, "force": force}
    outputs = _Outputs.of(
        cfg, out_dir, no_plots=no_plots, no_html=no_html, trace=True, **bag_options
    )
    _run(cfg, config, [controller], gains, outputs, mc=api.MonteCarlo.of(cfg, 1, seed))
