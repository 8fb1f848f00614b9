"""What the public API's calls do, behind :mod:`slipbench.api` (the façade that documents them).

Each function takes a prepared experiment, checks every argument before the first step that
may solve or write (obtaining the gains), and returns a frozen result; none prints.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from slipbench.closedloop.counter_rng import check_seed
from slipbench.config import Config
from slipbench.design.gains import CertifiedGains
from slipbench.errors import ArtifactError, UsageError
from slipbench.experiments.prepare import Prepared
from slipbench.experiments.results import ExportResult, SweepResult
from slipbench.experiments.score import ScoreResult

__all__ = [
    "compare",
    "export",
    "grid_axes",
    "margins",
    "obtain_gains",
    "read_log",
    "score",
    "sweep",
]

GainsLike = CertifiedGains | Path | str | None


def obtain_gains(prep: Prepared, gains: GainsLike = None) -> tuple[CertifiedGains, str]:
    """The gains for ``prep`` and a note on how they were obtained: certified gains (their
    config hash must match), an artefact path (read and re-checked), or None: reuse
    ``artifacts/<name>.h5`` if valid, else synthesise and write it."""
    from slipbench.experiments.gains import ensure_gains, load_gains

    if isinstance(gains, CertifiedGains):
        if gains.config_sha256 != prep.config_sha256:
            msg = (
                f"the gains belong to another design (config_sha256 {gains.config_sha256[:12]}..., "
                f"this config's is {prep.config_sha256[:12]}...)"
            )
            raise ArtifactError(msg)
        return gains, ""
    if gains is not None:
        return load_gains(Path(gains), prep), ""
    outcome = ensure_gains(prep)
    note = ""
    if outcome.action == "solved":
        note = (
            f"synthesised {outcome.gains.path} first ({outcome.reason}); "
            f"mu = {outcome.gains.mu:.6g}, certificate passed"
        )
    return outcome.gains, note


def read_log(path: Path | str, config=None, topics: Mapping[str, str | None] | None = None):
    """A recorded run's table (one-line errors naming the file, the line and the problem):
    a CSV in the ``trace.csv`` layout, or a ROS 2 bag (:func:`slipbench.experiments.score.
    bag_log`, which needs the ``config``; ``topics`` maps its roles to topics)."""
    from slipbench.bags import is_bag
    from slipbench.closedloop.recorded import read_table
    from slipbench.experiments.score import LOG_COLUMNS, bag_log

    if is_bag(path):
        return bag_log(Path(path), config, topics)
    if topics and any(v is not None for v in topics.values()):
        given = ", ".join(k for k, v in topics.items() if v is not None)
        msg = f"{path}: topics ({given}) are for a ROS 2 bag; this log is a CSV file"
        raise UsageError(msg)
    return read_table(Path(path), LOG_COLUMNS)


def compare(
    prep: Prepared,
    gains: GainsLike,
    runs: int | None,
    seed: int | None,
    *,
    on_step: Callable[[str, int], None] | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    chunk: int | None = None,
    include_log: Path | str | None = None,
    log_label: str | None = None,
    log_topics: Mapping[str, str | None] | None = None,
    keep: int | None = None,
    bands: bool = True,
):
    """:func:`slipbench.api.compare` of a prepared experiment."""
    from slipbench.experiments.compare import run_compare
    from slipbench.experiments.memory import check_budget, memory_message
    from slipbench.experiments.parallel import resolve_scheduler
    from slipbench.experiments.score import score_prepared, timing_warnings

    n_runs = prep.config.simulation.runs if runs is None else int(runs)
    if n_runs < 1:
        msg = f"runs must be >= 1, found {n_runs}"
        raise UsageError(msg)
    n_seed = prep.config.simulation.seed if seed is None else check_seed(seed)
    if chunk is not None and chunk < 1:
        msg = f"chunk must be >= 1, found {chunk}"
        raise UsageError(msg)
    if keep is not None and keep < 1:
        msg = f"keep must be >= 1 (run 0 draws the figures), found {keep}"
        raise UsageError(msg)
    scheduler = resolve_scheduler(scheduler, workers, "compare")
    check_budget(n_runs, prep.scenario.steps, len(prep.controllers))
    table = None if include_log is None else read_log(include_log, prep.config, log_topics)
    certified, note = obtain_gains(prep, gains)  # the first step that may solve or write
    log = None if table is None else score_prepared(prep, certified, table)
    executor = {"scheduler": scheduler, "workers": workers, "chunk": chunk}
    try:
        result = run_compare(
            prep,
            certified,
            n_runs,
            n_seed,
            on_step=on_step,
            gains_note=note,
            keep=keep,
            bands=bands,
            **executor,
        )
    except MemoryError:
        raise UsageError(memory_message(prep, n_runs)) from None
    if log is not None:
        label = log_label or Path(include_log).stem
        warnings = table.notes + timing_warnings(table, prep.spec.sample_time)
        result = result.with_log(label, log, str(include_log), warnings)
    return result


def margins(
    prep: Prepared,
    gains: GainsLike,
    runs: int | None,
    seed: int | None,
    axes: Sequence[str] | str | None,
    criterion: str | None,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    on_round: Callable[[int, int], None] | None = None,
):
    """:func:`slipbench.api.margins` of a prepared experiment: every argument checked (axes,
    criterion, runs, seed, scheduler, memory), then the gains obtained, then the searches."""
    from slipbench.experiments.compare import unavailable
    from slipbench.experiments.margins import (
        DEFAULT_CRITERION,
        parse_axes,
        parse_criterion,
        run_margins,
    )
    from slipbench.experiments.memory import check_budget
    from slipbench.experiments.parallel import resolve_scheduler

    names = parse_axes(axes)
    crit = parse_criterion(DEFAULT_CRITERION if criterion is None else criterion)
    n_runs = prep.config.simulation.runs if runs is None else int(runs)
    if n_runs < 1:
        msg = f"runs must be >= 1, found {n_runs}"
        raise UsageError(msg)
    n_seed = prep.config.simulation.seed if seed is None else check_seed(seed)
    scheduler = resolve_scheduler(scheduler, workers, "margins")
    check_budget(n_runs, prep.scenario.steps, 1, 1, "margins")
    certified, note = obtain_gains(prep, gains)  # the first step that may solve or write
    left_out = unavailable(prep.controllers, certified)
    if left_out:
        from dataclasses import replace

        kept = {k: v for k, v in prep.controllers.items() if k not in left_out}
        if not kept:
            name, why = next(iter(left_out.items()))
            msg = f"{name} cannot run: {why}; choose other --controllers"
            raise UsageError(msg)
        prep = replace(prep, controllers=kept)
    return run_margins(
        prep,
        certified,
        names,
        crit,
        n_runs,
        n_seed,
        scheduler=scheduler,
        workers=workers,
        on_round=on_round,
        gains_note=note,
        left_out=left_out,
    )


def score(table, prep: Prepared, gains: GainsLike, log: Path | str, label: str | None):
    """:func:`slipbench.api.score` of a log already read (:func:`read_log`)."""
    from slipbench.experiments.score import score_prepared, timing_warnings

    certified, note = obtain_gains(prep, gains)
    values = score_prepared(prep, certified, table)
    name = label or Path(log).stem
    warnings = table.notes + timing_warnings(table, prep.spec.sample_time)
    return ScoreResult(values, certified.mu, name, str(log), prep.name, note, warnings)


def grid_axes(grid: Mapping[str, Any] | Sequence, grid_file: Path | str | None = None) -> tuple:
    """:func:`slipbench.api.parse_grid`: the axes of ``grid``, then those of ``grid_file``."""
    from slipbench.config import read_yaml
    from slipbench.experiments.sweep import Axis, check_usage, parse_axis, parse_grid_file

    if isinstance(grid, Mapping):
        axes = parse_grid_file({"grid": dict(grid)}, "grid")
    else:
        axes = [g if isinstance(g, Axis) else parse_axis(g) for g in grid]
    if grid_file is not None:
        axes += parse_grid_file(read_yaml(Path(grid_file)), str(grid_file))
    check_usage(axes, None, None)
    return tuple(axes)


def _sweep_request(
    base: Config,
    compare: bool,
    runs: int | None,
    seed: int | None,
    controllers: Sequence[str] | str | None,
):
    """The compare of every certified point (None without ``compare``); ``runs`` >= 1 and
    ``seed`` as in :func:`compare`."""
    from slipbench.experiments.prepare import fast_controllers, resolve_controllers
    from slipbench.experiments.sweep import CompareRequest

    if runs is not None and runs < 1:
        msg = f"runs must be >= 1, found {runs}"
        raise UsageError(msg)
    if seed is not None:
        seed = check_seed(seed)
    if not compare:
        return None
    if controllers:
        names = tuple(resolve_controllers(base, controllers))
    else:
        names = fast_controllers(base.controllers.enabled())
    return CompareRequest(
        runs=int(base.simulation.runs if runs is None else runs),
        seed=int(base.simulation.seed if seed is None else seed),
        controllers=names,
    )


def sweep(
    config: Config | Path | str,
    grid: Mapping[str, Any] | Sequence,
    runs_of: Mapping[str, Any],
    executor: Mapping[str, Any],
    cache: Path | str,
    force: bool,
    overrides: Mapping[str, Any] | Sequence[str] | None,
    metric: str = "mu",
) -> SweepResult:
    """:func:`slipbench.api.sweep`: every argument checked, then the points run.

    ``runs_of`` holds ``compare``, ``runs``, ``seed``, ``controllers``; ``executor`` holds
    ``scheduler``, ``workers``, ``on_result`` (as the API's keywords of the same names);
    ``metric`` is the one the figure will show, checked here before any work.
    """
    from slipbench.config import apply_overrides, parse_config, read_yaml
    from slipbench.experiments.sweep import (
        check_metric,
        check_usage,
        grid_points,
        point_configs,
        run_sweep,
    )

    if isinstance(config, Config):
        raw, source = config.model_dump(mode="json"), config.name
    else:
        raw, source = read_yaml(Path(config)), str(config)
    raw = apply_overrides(raw, overrides)
    base = config if isinstance(config, Config) and not overrides else parse_config(raw, source)
    axes = grid_axes(grid)
    scheduler = check_usage(axes, executor["scheduler"], executor["workers"])
    request = _sweep_request(base, **runs_of)
    check_metric(metric, request.controllers if request is not None else ())
    if request is not None:
        from slipbench.closedloop.trajectories import time_grid
        from slipbench.experiments.memory import check_budget

        steps = time_grid(base.trajectory.duration, base.sample_time).size
        points = math.prod(len(a.values) for a in axes)
        check_budget(request.runs, steps, len(request.controllers), points, "sweep --compare")
    results = run_sweep(
        point_configs(raw, axes),
        request,
        cache=Path(cache),
        force=force,
        **{**executor, "scheduler": scheduler},
    )
    return SweepResult(tuple(axes), tuple(grid_points(axes)), tuple(results), base)


def export(
    source: CertifiedGains | Prepared | Config | Path | str,
    out_dir: Path | str | None,
    fmt: str,
    options: Mapping[str, Any],
    overrides: Mapping[str, Any] | Sequence[str] | None = None,
) -> ExportResult:
    """:func:`slipbench.api.export_law`: options first, then the source (gains, an artefact
    path, or a config, prepared here), then the staged output and only then a solve if the
    config has no valid artefact; ``options`` are ``precision``, ``prefix`` and ``node``."""
    from slipbench.config import load_config
    from slipbench.experiments.prepare import prepare
    from slipbench.export.formats import check_options, export_law
    from slipbench.export.lawdata import LawData
    from slipbench.io import staged_output

    check_options(fmt, **options)
    gains, prep, note = None, None, ""
    if isinstance(source, CertifiedGains):
        gains, name = source, source.config_name
    elif isinstance(source, str | Path) and Path(source).suffix in (".h5", ".hdf5"):
        if overrides:
            msg = "--set applies to a config, not to an artefact"
            raise UsageError(msg)
        gains = CertifiedGains.read(Path(source))
        name = gains.config_name or Path(source).stem
    else:
        prep = source
        if isinstance(source, str | Path):
            prep = prepare(load_config(source, overrides), closed_loop=False, source=str(source))
        elif isinstance(source, Config):
            prep = prepare(source, closed_loop=False)
        name = prep.name
    out = Path(out_dir) if out_dir is not None else Path("out") / name / f"export-{fmt}"
    with staged_output(out) as stage:  # an unwritable out_dir fails here, before any solve
        if gains is None:
            gains, note = obtain_gains(prep)
        written = export_law(LawData.from_gains(gains), stage, fmt, **options)
    return ExportResult(gains, note, out, tuple(out / p.name for p in written))
