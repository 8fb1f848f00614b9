"""The public Python API of slipbench: every CLI command is one of these calls.

The names are re-exported by :mod:`slipbench` (``import slipbench; slipbench.compare(...)``).
Paths in the examples are relative to the repository root; the gains default to
``artifacts/<name>.h5`` in the working directory, as on the command line.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from slipbench.closedloop.metrics import METRICS
from slipbench.closedloop.traces import MetricSpec, Traces
from slipbench.config import Config
from slipbench.config import load_config as _load_config
from slipbench.design.gains import CertifiedGains
from slipbench.errors import ArtifactError, UsageError
from slipbench.experiments.compare import CompareResult
from slipbench.experiments.prepare import Prepared, prepare
from slipbench.export.lawdata import load_law

__all__ = [
    "SweepResult",
    "compare",
    "load_config",
    "load_gains",
    "load_law",
    "obtain_gains",
    "prepare",
    "score",
    "simulate",
    "sweep",
    "synthesize",
]

GainsLike = CertifiedGains | Path | str | None


def load_config(path: Path | str, overrides: Mapping[str, Any] | None = None) -> Config:
    """Read and validate a YAML config.

    Parameters
    ----------
    path : path-like
        The YAML file (see the README's "Configuration").
    overrides : mapping of str to object, optional
        Dotted keys to values, applied before validation with the meaning of ``--set``: an
        integer component indexes a list (``{"design.slip.1": 0.25}``).  A list of
        ``"key=value"`` strings (values parsed as YAML) is accepted too.

    Returns
    -------
    Config
        Frozen and validated.

    Raises
    ------
    ConfigError
        One line naming the key, what was expected and what was found.

    Examples
    --------
    >>> import slipbench
    >>> cfg = slipbench.load_config("configs/paper.yaml", {"design.R": [5, 5]})
    >>> cfg.design.R
    ((5.0, 0.0), (0.0, 5.0))
    >>> slipbench.load_config("configs/paper.yaml", {"design.slip.1": "a lot"})
    Traceback (most recent call last):
    ...
    slipbench.errors.ConfigError: configs/paper.yaml: design.slip.1: expected a valid number; ...
    """
    return _load_config(path, overrides)


def _prepared(config, controllers=None, *, closed_loop=True) -> Prepared:
    """A :class:`Prepared` from a prepared experiment (as is), a config, or a config path."""
    if isinstance(config, Prepared):
        if controllers is not None:
            msg = "controllers are chosen when the experiment is prepared, not again"
            raise UsageError(msg)
        return config
    source = ""
    if isinstance(config, str | Path):
        source = str(config)
        config = _load_config(config)
    return prepare(config, controllers, closed_loop=closed_loop, source=source)


def synthesize(config: Config | Path | str) -> CertifiedGains:
    """Solve the LMI problem (40) for ``config`` and certify the answer (nothing is written).

    Returns
    -------
    CertifiedGains
        ``.mu``, ``.P``, ``.S``, ``.gains`` (16, 2, 3), ``.vertices`` (16, 4), ``.certificate``,
        ``.config_sha256``, ``.save(path)`` and ``.law()``.

    Raises
    ------
    DesignRefused
        The design is meaningless (e.g. eta_bar <= 0); nothing was solved.
    DesignInfeasible
        Problem (40) has no solution (``.groups`` names the constraint groups).
    SolverFailed
        The solver crashed or returned a status other than optimal.
    DesignUncertified
        The solver's answer fails slipbench's certificate.

    Examples
    --------
    >>> import slipbench
    >>> gains = slipbench.synthesize(slipbench.load_config("configs/paper.yaml"))
    >>> round(gains.mu, 3), gains.gains.shape, gains.certificate.passed
    (147.674, (16, 2, 3), True)
    >>> law = gains.law()
    >>> law([[0.0, 0.0, 0.0]], [[1.0, 1.0]], [[0.2, 0.2]])  # no error: v_ref / (1 - i)
    array([[1.25, 1.25]])
    """
    from slipbench.experiments.gains import solve

    return solve(_prepared(config, closed_loop=False))


def load_gains(path: Path | str, config: Config | Path | str | None = None) -> CertifiedGains:
    """Read a gain artefact (``.h5``) and re-check it.

    Parameters
    ----------
    path : path-like
        The artefact.
    config : Config, optional
        The config it must belong to (same ``config_sha256``); by default the config stored in
        the artefact, whose hash must match.

    Raises
    ------
    ArtifactError
        Missing, unreadable, edited, stale, or failing the certificate on load.

    Examples
    --------
    >>> import slipbench
    >>> cfg = slipbench.load_config("configs/paper.yaml")
    >>> path = slipbench.synthesize(cfg).save("artifacts/doc-paper.h5")
    >>> slipbench.load_gains(path, cfg).certificate.passed
    True
    >>> slipbench.load_gains(path, slipbench.load_config("configs/low_slip.yaml"))
    Traceback (most recent call last):
    ...
    slipbench.errors.ArtifactError: artifacts/doc-paper.h5: ...
    """
    from slipbench.experiments.gains import load_gains as load_for

    if config is None:
        return CertifiedGains.read(Path(path))
    return load_for(Path(path), _prepared(config, closed_loop=False))


def obtain_gains(prep: Prepared, gains: GainsLike = None) -> tuple[CertifiedGains, str]:
    """The gains for ``prep`` and a note on how they were obtained.

    ``gains`` may be certified gains (their config hash must match), an artefact path (read and
    re-checked), or None: reuse ``artifacts/<name>.h5`` if valid, else synthesise and write it.
    """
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


def compare(
    config: Config | Path | str,
    gains: GainsLike = None,
    *,
    runs: int | None = None,
    seed: int | None = None,
    controllers: Sequence[str] | str | None = None,
    on_step: Callable[[str, int], None] | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    chunk: int | None = None,
    include_log: Path | str | None = None,
    log_label: str | None = None,
) -> CompareResult:
    """Run the controllers on the same noisy Monte Carlo runs and summarise the metrics.

    Parameters
    ----------
    config : Config
        The experiment (a path is loaded first; a
        :class:`~slipbench.experiments.prepare.Prepared` one is used as it is).
    gains : CertifiedGains or path, optional
        The design; by default ``artifacts/<name>.h5`` is reused, or synthesised and written.
    runs, seed : int, optional
        Monte Carlo runs and root seed (default: ``simulation.runs``, ``simulation.seed``).
    controllers : sequence of str, optional
        Registered controller names (default: the config's ``controllers`` section).
    on_step : callable, optional
        ``on_step(controller, k)`` after each simulated step (progress display).
    scheduler : str, optional
        ``"none"`` (the default for None): in this process; ``"local"``: a new Dask
        LocalCluster (``workers`` processes, default one per core); else a Dask scheduler
        address (``workers`` cannot be given then).  On a cluster the runs
        are split into chunks of ``chunk`` runs and the per-run metrics merged in run order: the
        same metrics as in this process; the traces kept are those of the first runs
        (all up to 1000 runs in process).
    include_log : path, optional
        A recorded run (``trace.csv`` layout, see :func:`score`) added as one more column,
        labelled ``log_label`` (default: the file's stem).

    Returns
    -------
    CompareResult
        ``.metrics`` (rows as metrics.csv), ``.per_run``, ``.traces[name]``, ``.write(out_dir)``;
        in Jupyter it renders as the metrics table.  Numbers are simulation estimates, not
        certified bounds.

    Examples
    --------
    >>> import slipbench
    >>> cfg = slipbench.load_config("configs/paper.yaml")
    >>> res = slipbench.compare(cfg, runs=2, controllers=["canudas", "adaptive"])
    >>> sorted(res.traces), res.metrics[0][:2]
    (['adaptive', 'canudas'], ('canudas', 'rms_e_x'))
    >>> print(res.table().splitlines()[4])
    | metric [unit] | canudas | adaptive |
    """
    prep = _prepared(config, controllers)
    n_runs = prep.config.simulation.runs if runs is None else int(runs)
    n_seed = prep.config.simulation.seed if seed is None else int(seed)
    if n_runs < 1 or n_seed < 0:
        msg = f"runs must be >= 1 and seed >= 0, found runs {n_runs}, seed {n_seed}"
        raise UsageError(msg)
    from slipbench.experiments.compare import run_compare
    from slipbench.experiments.parallel import resolve_scheduler

    scheduler = resolve_scheduler(scheduler, workers, "compare")  # before any solve or write

    table = None if include_log is None else read_log(include_log)  # before any solve or write
    certified, note = obtain_gains(prep, gains)
    if chunk is not None and chunk < 1:
        msg = f"chunk must be >= 1, found {chunk}"
        raise UsageError(msg)
    log = None if table is None else _score(prep, certified, table)
    try:
        result = run_compare(
            prep,
            certified,
            n_runs,
            n_seed,
            on_step=on_step,
            gains_note=note,
            scheduler=scheduler,
            workers=workers,
            chunk=chunk,
        )
    except MemoryError:
        raise UsageError(_memory_message(prep, n_runs)) from None
    if log is not None:
        label = log_label or Path(include_log).stem
        result = result.with_log(label, log, str(include_log))
    return result


def read_log(path: Path | str):
    """A recorded run's table (one-line errors naming the file, the line and the problem)."""
    from slipbench.closedloop.recorded import read_table
    from slipbench.closedloop.traces import LOG_COLUMNS

    return read_table(Path(path), LOG_COLUMNS)


def _score(prep: Prepared, gains: CertifiedGains, table) -> dict:
    from slipbench.experiments.score import score_log

    spec, limit = prep.spec, prep.config.simulation.divergence_limit
    metric = MetricSpec.of(gains.P, spec.error_max, spec.max_wheel_speed, spec.sample_time, limit)
    return score_log(table, metric)


def score(
    log: Path | str, config: Config | Path | str, gains: GainsLike = None
) -> dict[str, float | None]:
    """Score a recorded run with the metrics of :func:`compare` (None: not available).

    ``log`` is a CSV in the ``trace.csv`` layout: at least ``t,x,y,theta,x_ref,y_ref,
    theta_ref`` (the wheel columns ``v_r,v_l``, inputs ``u1,u2`` and commands ``v_r_cmd,
    v_l_cmd`` are optional); ``config`` gives the state box, v^M, the divergence limit and the
    design whose ellipsoid ``ellipsoid_fraction`` uses.

    Examples
    --------
    >>> import slipbench
    >>> tr = slipbench.simulate("configs/paper.yaml", controller="adaptive")
    >>> path = tr.write_csv("out/doc-trace.csv")
    >>> m = slipbench.score(path, "configs/paper.yaml")
    >>> round(m["rms_e_y"], 4), m["slip_clip_fraction"]
    (0.021, None)
    """
    table = read_log(log)
    prep = _prepared(config, closed_loop=False)
    certified, _ = obtain_gains(prep, gains)
    return _score(prep, certified, table)


def _memory_message(prep: Prepared, runs: int) -> str:
    """One line: how much the runs need, and how many would fit in the memory available now.

    Up to ``CHUNK_RUNS`` runs every controller's full traces are held; beyond, a chunk of that
    many runs of one controller at a time plus the per-run metrics, so fewer runs do not help
    then, a shorter trajectory does.
    """
    import os

    from slipbench.experiments.compare import CHUNK_RUNS

    steps, n_ctrl = prep.scenario.steps, len(prep.controllers)
    metrics = 8 * len(METRICS) * n_ctrl  # per run, kept for every run
    try:
        free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        free = 0
    if runs <= CHUNK_RUNS:
        per_run = 8 * steps * (7 + 2 + 16 * n_ctrl) + metrics  # noise, slip, every trace
        need = runs * per_run
        fit = f"; about {max(int(0.8 * free // per_run), 0)} runs would fit now" if free else ""
    else:
        need = 8 * steps * CHUNK_RUNS * (7 + 2 + 16) + runs * metrics  # one chunk, one law
        fit = f" (they run in chunks of {CHUNK_RUNS}: fewer runs hardly help)"
    return (
        f"out of memory: {runs} runs of {steps} steps with {n_ctrl} controllers need about "
        f"{need / 1e9:.1f} GB{fit} (use fewer --runs, a shorter trajectory.duration, or fewer "
        "--controllers)"
    )


def simulate(
    config: Config | Path | str,
    gains: GainsLike = None,
    *,
    controller: str = "adaptive",
    runs: int = 1,
    seed: int | None = None,
) -> Traces:
    """Simulate ``runs`` closed loops of one controller; the same runs as :func:`compare`'s.

    Returns
    -------
    Traces
        Time-major traces (axis 0 time, axis 1 run); ``.write_csv(path)`` writes run 0 as
        ``trace.csv``.

    Examples
    --------
    >>> import slipbench
    >>> tr = slipbench.simulate("configs/paper.yaml", controller="canudas")
    >>> tr.e_true.shape  # 600 samples of 0.1 s, one run, (e_x, e_y, e_theta)
    (601, 1, 3)
    """
    return compare(config, gains, runs=runs, seed=seed, controllers=[controller]).traces[controller]


@dataclass(frozen=True, eq=False)
class SweepResult:
    """The table of a design-space sweep: one :class:`~slipbench.experiments.sweep.SweepPoint`
    per grid point (first axis slowest)."""

    axes: tuple
    points: tuple[tuple, ...]
    results: tuple

    def to_csv(self) -> str:
        """``sweep.csv`` (see the README's "Design-space sweeps")."""
        from slipbench.experiments.sweep import rows_to_csv

        return rows_to_csv(self.axes, self.points, self.results)

    def labels(self) -> list[str]:
        """``key=value, ...`` of every point."""
        from slipbench.experiments.sweep import point_label

        return [point_label(self.axes, values) for values in self.points]

    def _repr_markdown_(self) -> str:
        lines = ["| point | status | mu | reason |", "|---|---|---|---|"]
        for label, r in zip(self.labels(), self.results, strict=True):
            mu = "" if r.mu is None or r.status != "certified" else f"{r.mu:.6g}"
            lines.append(f"| {label} | {r.status.value} | {mu} | {r.reason} |")
        return "\n".join(lines) + "\n"

    def write(self, out_dir: Path | str, *, metric: str = "mu") -> list[Path]:
        """Write sweep.csv, sweep.parquet (when pyarrow is installed), the figures and
        verdict.md, each atomically (:func:`~slipbench.experiments.sweep.write_sweep`)."""
        from slipbench.experiments.sweep import write_sweep

        return write_sweep(Path(out_dir), self.axes, self.points, self.results, metric)

    def verdicts(self):
        """Does a certified design beat [13] and the LTV law with slip compensation on lateral
        error at equal or better smoothness? (see :func:`~slipbench.experiments.sweep.
        tuning_verdicts`; empty unless the sweep compared them)."""
        from slipbench.experiments.sweep import tuning_verdicts

        return tuning_verdicts(self.labels(), self.results)


def sweep(
    config: Config | Path | str,
    grid: Mapping[str, Any] | Sequence[str],
    *,
    compare: bool = False,
    runs: int | None = None,
    seed: int | None = None,
    controllers: Sequence[str] | str | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    cache: Path | str = Path("artifacts/sweeps"),
    force: bool = False,
    overrides: Mapping[str, Any] | Sequence[str] | None = None,
    on_result: Callable | None = None,
) -> SweepResult:
    """Synthesise and certify (and with ``compare`` simulate) every point of a grid.

    Parameters
    ----------
    config : path-like or Config
        The base experiment.  A path is read once; ``overrides`` (``--set``) apply to it first.
    grid : mapping, or sequence of str or Axis
        ``{dotted.key: [values] | "start:stop:step"}``, or ``--grid`` strings
        ``"key=start:stop:step"`` / ``"key=v1,v2"`` (or parsed axes).  The grid is the
        cartesian product.
    compare : bool
        Also run the Monte Carlo compare on every certified point (``runs``, ``seed``,
        ``controllers``; default controllers: the config's, without slow ones).
    scheduler : str, optional
        ``"local"`` (the default for None): a new Dask LocalCluster (one worker per core, or
        ``workers``); ``"none"``: serially in this process; else a Dask scheduler address
        (``workers`` cannot be given then).
    cache : path-like
        Per-point result cache; ``force`` recomputes.

    Returns
    -------
    SweepResult
        ``.results`` (one typed point each), ``.to_csv()``, ``.write(out_dir)``.

    Examples
    --------
    >>> import slipbench
    >>> res = slipbench.sweep("configs/paper.yaml", {"design.slip.1": [0.3, 0.4]},
    ...                       scheduler="none", cache="artifacts/doc-sweeps")
    >>> [r.status.value for r in res.results]
    ['certified', 'refused']
    """
    from slipbench.config import apply_overrides, parse_config, read_yaml
    from slipbench.experiments.prepare import fast_controllers, resolve_controllers
    from slipbench.experiments.sweep import (
        Axis,
        CompareRequest,
        check_usage,
        grid_points,
        parse_axis,
        parse_grid_file,
        point_configs,
        run_sweep,
    )

    if isinstance(config, Config):
        raw, source = config.model_dump(mode="json"), config.name
    else:
        raw, source = read_yaml(Path(config)), str(config)
    raw = apply_overrides(raw, overrides)
    base = parse_config(raw, source)
    if isinstance(grid, Mapping):
        axes = parse_grid_file({"grid": dict(grid)}, "grid")
    else:
        axes = [g if isinstance(g, Axis) else parse_axis(g) for g in grid]
    scheduler = check_usage(axes, scheduler, workers)
    request = None
    if compare:
        if controllers:
            names = tuple(resolve_controllers(base, controllers))
        else:
            names = fast_controllers(base.controllers.enabled())
        request = CompareRequest(
            runs=int(runs or base.simulation.runs),
            seed=int(base.simulation.seed if seed is None else seed),
            controllers=names,
        )
    configs = point_configs(raw, axes)
    results = run_sweep(
        configs,
        request,
        cache=Path(cache),
        force=force,
        scheduler=scheduler,
        workers=workers,
        on_result=on_result,
    )
    return SweepResult(tuple(axes), tuple(grid_points(axes)), tuple(results))
