"""Design-space sweeps: a grid of configs, each synthesised, certified and optionally compared.

Parsing grid axes, expanding the cartesian product into configs (each validated once),
evaluating one point (:func:`evaluate_point`, the function a Dask worker runs), the cache key of
a point, running every point from the cache or on a scheduler (:func:`run_sweep`; where it runs
is ``slipbench.experiments.parallel``'s vocabulary), and the rows of ``sweep.csv``.  No
printing; the figures are drawn by :mod:`slipbench.report.sweep_figures` from plain rows.

A point's status (``PointStatus``) is one of ``certified``, ``refused`` (the design is
meaningless; the reason names the numbers), ``infeasible`` (problem (40) has no solution; the
reason names the constraint group), ``solver_failed`` (crash or a status other than optimal) or
``uncertified`` (the solver's answer fails the certificate).
"""

from __future__ import annotations

import enum
import itertools
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from slipbench import __version__
from slipbench.closedloop.controllers import registry
from slipbench.config import Config, apply_overrides, canonical_sha256, parse_config
from slipbench.config.load import QUOTE_LIMIT, load_yaml, quote
from slipbench.design.certificate import FIGURES
from slipbench.errors import (
    ConfigError,
    DesignInfeasible,
    DesignRefused,
    DesignUncertified,
    SolverFailed,
    UsageError,
)
from slipbench.experiments.parallel import map_tasks
from slipbench.experiments.requests import Executor, MonteCarlo
from slipbench.io import atomic_path, csv_cell, json_text, write_text

__all__ = [
    "TIMING_COLUMNS",
    "Axis",
    "CompareRequest",
    "PointStatus",
    "SweepPoint",
    "SweepResult",
    "base_config",
    "cache_key",
    "check_usage",
    "evaluate_point",
    "grid_points",
    "parse_axis",
    "parse_grid",
    "parse_grid_file",
    "point_configs",
    "point_label",
    "rows_to_csv",
    "run_sweep",
    "sweep_grid",
    "write_sweep",
]

#: Part of every cached point's key: /2 since compare points carry slip_error_max and
#: ellipsoid_exit_fraction (a /1 point would leave those cells blank), so old caches are re-run.
POINT_SCHEMA = "slipbench.sweep-point/2"
#: The most points a grid may have, per axis and in all (each point is a config validated,
#: and a design solved, up front): checked before the product is built.
MAX_GRID_POINTS = 100_000
CERT_COLUMNS = FIGURES
#: Columns that hold wall-clock timings (they differ between runs and executors).
TIMING_COLUMNS = ("compile_s", "solve_s", "certificate_s", "total_s", "point_s")


@dataclass(frozen=True)
class Axis:
    """One grid axis: a dotted config key (integers index lists) and its values."""

    key: str
    values: tuple

    def label(self, value: Any) -> str:
        return json_text(value) if isinstance(value, list | tuple | dict) else repr(value)


def _range(text: str, where: str) -> list[float] | None:
    parts = text.split(":")
    if len(parts) != 3:
        return None
    if not text.isascii():
        msg = f"{where[:QUOTE_LIMIT]}: expected numbers in ASCII digits"
        raise ConfigError(msg)
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        return None
    if not all(math.isfinite(v) for v in (start, stop, step)) or step <= 0 or stop < start:
        msg = f"{where}: expected start:stop:step with step > 0 and stop >= start, found {text!r}"
        raise ConfigError(msg)
    n = math.floor((stop - start) / step + 1e-9) + 1
    if n > MAX_GRID_POINTS:
        msg = f"{where}: {n} values is too many for one axis"
        raise ConfigError(msg)
    return [float(np.round(start + i * step, 12)) for i in range(n)]


def parse_axis(text: str) -> Axis:
    """``key=start:stop:step`` (stop included) or ``key=v1,v2,...`` (values parsed as YAML).

    ``design.slip.1=0.2:0.45:0.05`` gives 0.2, 0.25, ..., 0.45;
    ``design.R=[1,1],[10,10]`` gives two lists.
    """
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    where = f"--grid {quote(text)}"
    if not sep or not key or not raw:
        msg = f"{where}: expected dotted.key=start:stop:step or dotted.key=v1,v2,..."
        raise ConfigError(msg)
    values = _range(raw, where)
    if values is None:
        try:
            values = load_yaml(f"[{raw}]")
        except yaml.YAMLError as exc:
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            msg = f"{where}: values are not valid YAML: {problem[:QUOTE_LIMIT]}"
            raise ConfigError(msg) from exc
    return _axis(key, values, where)


def _axis(key: str, values: Sequence, where: str) -> Axis:
    if not isinstance(values, list) or not values:
        msg = f"{where}: expected at least one value"
        raise ConfigError(msg)
    return Axis(key, tuple(values))


def parse_grid_file(data: Mapping[str, Any], source: str) -> list[Axis]:
    """Axes from a mapping ``{grid: {key: "start:stop:step" | [values]}}``."""
    grid = data.get("grid") if isinstance(data, Mapping) else None
    extra = sorted(set(data) - {"grid"}) if isinstance(data, Mapping) else []
    if not isinstance(grid, Mapping) or not grid or extra:
        msg = f"{source}: expected a mapping with one key 'grid' of key: values pairs"
        raise ConfigError(msg)
    axes = []
    for key, spec in grid.items():
        where = f"{source}: grid.{key}"
        if isinstance(spec, str):
            values = _range(spec, where)
            if values is None:
                msg = f"{where}: expected start:stop:step or a list, found {quote(spec)}"
                raise ConfigError(msg)
        else:
            values = spec
        axes.append(_axis(str(key), values, where))
    return axes


def check_usage(axes: Sequence[Axis]) -> None:
    """The grid's usage rules, checked before anything is read, solved or written: at least
    one axis, no key swept by two axes, and at most :data:`MAX_GRID_POINTS` points in all.

    Raises
    ------
    UsageError
        No axis, a key given twice (or inside another), or a grid larger than
        :data:`MAX_GRID_POINTS`.
    """
    if not axes:
        msg = "no grid: give at least one axis (--grid KEY=SPEC, repeatable, or --grid-file)"
        raise UsageError(msg)
    seen: dict[tuple[str, ...], str] = {}
    for a in axes:
        path = tuple(p.strip() for p in a.key.split("."))
        for other, key in seen.items():
            n = min(len(path), len(other))
            if path[:n] == other[:n]:
                how = "given twice" if path == other else f"overlaps --grid {key}"
                msg = f"--grid {a.key}: {how} (each key may be swept by one axis only)"
                raise UsageError(msg)
        seen[path] = a.key
    total = math.prod(len(a.values) for a in axes)  # the product is never built beyond the cap
    if total > MAX_GRID_POINTS:
        sizes = " x ".join(str(len(a.values)) for a in axes)
        msg = (
            f"the grid has {sizes} = {total} grid points, more than {MAX_GRID_POINTS}: "
            "use coarser steps or fewer axes (or split the sweep)"
        )
        raise UsageError(msg)


def parse_grid(
    grid: Mapping[str, Any] | Sequence = (), grid_file: Path | str | None = None
) -> tuple[Axis, ...]:
    """The axes of a sweep grid: ``{dotted.key: [values] | "start:stop:step"}``, or ``--grid``
    strings ``"key=start:stop:step"`` / ``"key=v1,v2"`` (or parsed axes), then the axes of a
    ``--grid-file`` (``{grid: {key: spec}}``), checked (``check_usage``).  Raises
    ``UsageError`` for an empty grid, ``ConfigError`` for a malformed axis.

    Examples
    --------
    >>> import slipbench
    >>> [(a.key, a.values) for a in slipbench.parse_grid(["design.slip.1=0.2:0.3:0.05"])]
    [('design.slip.1', (0.2, 0.25, 0.3))]
    """
    from slipbench.config import read_yaml

    if isinstance(grid, Mapping):
        axes = parse_grid_file({"grid": dict(grid)}, "grid")
    else:
        axes = [g if isinstance(g, Axis) else parse_axis(g) for g in grid]
    if grid_file is not None:
        axes += parse_grid_file(read_yaml(Path(grid_file)), str(grid_file))
    check_usage(axes)
    return tuple(axes)


def metric_names(controllers: Sequence[str] = ()) -> tuple[str, ...]:
    """What ``--metric`` may name: mu, eta_bar, a certificate or timing column, and
    ``controller.metric`` of the compared ``controllers``."""
    from slipbench.closedloop.metrics import METRICS

    compared = tuple(f"{c}.{m}" for c in controllers for m in METRICS)
    return ("mu", "eta_bar", *CERT_COLUMNS, *TIMING_COLUMNS, *compared)


def check_metric(metric: str, controllers: Sequence[str] = ()) -> str:
    """``metric`` if the sweep figure can show it (:func:`metric_names`).

    Raises
    ------
    UsageError
        Listing what is allowed.
    """
    allowed = metric_names(controllers)
    if metric in allowed:
        return metric
    plain = ", ".join(allowed[: 2 + len(CERT_COLUMNS) + len(TIMING_COLUMNS)])
    with_compare = (
        f", or controller.metric of {', '.join(controllers)} (e.g. {allowed[-1]})"
        if controllers
        else "; controller.metric (e.g. canudas.rms_e_y) needs --compare"
    )
    msg = f"--metric {metric!r}: expected one of {plain}{with_compare}"
    raise UsageError(msg)


def grid_points(axes: Sequence[Axis]) -> list[tuple]:
    """The cartesian product of the axes' values, first axis slowest."""
    return list(itertools.product(*(a.values for a in axes)))


def point_label(axes: Sequence[Axis], values: Sequence) -> str:
    """``key=value, ...`` of one grid point."""
    return ", ".join(f"{a.key}={a.label(v)}" for a, v in zip(axes, values, strict=True))


def point_configs(base: Mapping[str, Any], axes: Sequence[Axis]) -> list[Config]:
    """Validated configs of every grid point, each validated once (a malformed point is a
    :class:`ConfigError` naming it).  ``base`` is the raw mapping with any ``--set`` applied."""
    configs = []
    for values in grid_points(axes):
        sets = {a.key: v for a, v in zip(axes, values, strict=True)}
        where = point_label(axes, values)
        try:
            raw = apply_overrides(base, sets)
        except ConfigError as exc:  # its text names the option of the overrides, --set
            text = str(exc).removeprefix("--set ")
            msg = f"--grid {text} (grid point {where})"
            raise ConfigError(msg) from None
        configs.append(parse_config(raw, f"grid point {where}"))
    return configs


@dataclass(frozen=True)
class CompareRequest:
    """What ``--compare`` runs on every certified point: the Monte Carlo runs and seed, and the
    controllers (their names, checked)."""

    runs: int
    seed: int
    controllers: tuple[str, ...]

    @classmethod
    def of(
        cls, base: Config, mc: MonteCarlo, controllers: Sequence[str] | str | None = None
    ) -> CompareRequest:
        """``mc`` on ``controllers`` (checked against the registry; default: ``base``'s
        controllers without slow ones)."""
        from slipbench.experiments.prepare import fast_controllers, resolve_controllers

        if controllers:
            names = tuple(resolve_controllers(base, controllers))
        else:
            names = fast_controllers(base.controllers.enabled())
        return cls(mc.runs, mc.seed, names)

    @property
    def mc(self) -> MonteCarlo:
        """The runs and seed as a :class:`~slipbench.experiments.requests.MonteCarlo`."""
        return MonteCarlo(self.runs, self.seed)


def cache_key(config: Config, compare: CompareRequest | None) -> str:
    """SHA-256 identifying a point's result: the design, and what compare runs (if any)."""
    payload: dict[str, Any] = {
        "schema": POINT_SCHEMA,
        "version": __version__,
        "design": config.design_dict(),
    }
    if compare is not None:
        dumped = config.model_dump(mode="json", include={"trajectory", "simulation", "controllers"})
        if plant := config.plant_dict():  # robot keys of the plant, not of the design
            dumped["robot"] = plant
        request = {**asdict(compare), "controllers": list(compare.controllers)}
        payload["compare"] = {"config": dumped, "request": request}  # kept apart: both name
        # "controllers" (the config's gains vs the list of names to run)
    return canonical_sha256(payload)


class PointStatus(str, enum.Enum):
    """The outcome of one grid point."""

    CERTIFIED = "certified"
    REFUSED = "refused"
    INFEASIBLE = "infeasible"
    SOLVER_FAILED = "solver_failed"
    UNCERTIFIED = "uncertified"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class SweepPoint:
    """The result of one grid point.

    Attributes
    ----------
    status : PointStatus
        What happened.
    reason : str
        Why, when not certified (names the numbers or the constraint group).
    mu, eta_bar : float or None
        Cost bound (certified points; the solver's value for uncertified ones) and the input
        headroom of (32) [m/s].
    certificate : dict
        The certificate figures of :data:`CERT_COLUMNS` (solved points).
    timings : dict
        :data:`TIMING_COLUMNS` [s].
    metrics : dict
        With ``--compare``: controller -> metric -> mean.
    cached : bool
        Read from the cache rather than computed now.
    """

    status: PointStatus
    reason: str = ""
    mu: float | None = None
    eta_bar: float | None = None
    certificate: dict[str, float] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    metrics: dict[str, dict[str, float]] = field(default_factory=dict)
    cached: bool = False

    def to_json(self) -> dict[str, Any]:
        """The cache file's mapping (``cached`` is not stored)."""
        out = asdict(self)
        out["status"] = self.status.value
        del out["cached"]
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any], *, cached: bool = False) -> SweepPoint:
        """Inverse of :meth:`to_json`; raises ``ValueError``/``KeyError``/``TypeError`` on a
        mapping of another form.  The cache file holds a non-finite number as null (JSON has
        no NaN); in the number tables a null is read back as NaN, not a number either way."""

        def numbers(table: Mapping[str, Any]) -> dict[str, Any]:
            return {k: float("nan") if v is None else v for k, v in dict(table).items()}

        fields = {k: data[k] for k in ("reason", "mu", "eta_bar")}
        return cls(
            PointStatus(data["status"]),
            certificate=numbers(data["certificate"]),
            timings=numbers(data["timings"]),
            metrics={c: numbers(t) for c, t in dict(data["metrics"]).items()},
            cached=cached,
            **fields,
        )

    def row(self) -> dict[str, Any]:
        """The point as plain data: sweep.csv's columns (without the axes) to values,
        ``status`` as text, ``controller.metric`` for the compared metrics (what
        :mod:`slipbench.report.sweep_figures` draws)."""
        return {
            "status": self.status.value,
            "reason": self.reason,
            "cached": self.cached,
            "mu": self.mu,
            "eta_bar": self.eta_bar,
            **self.certificate,
            **self.timings,
            **{f"{c}.{m}": v for c, table in self.metrics.items() for m, v in table.items()},
        }

    def value(self, name: str) -> float | None:
        """``mu``, ``eta_bar``, a certificate or timing column, or ``controller.metric``."""
        if name in ("mu", "eta_bar"):
            return getattr(self, name)
        for table in (self.certificate, self.timings):
            if name in table:
                return table[name]
        ctrl, _, metric = name.partition(".")
        return self.metrics.get(ctrl, {}).get(metric)


@dataclass(frozen=True, eq=False)
class SweepResult:
    """The table of a design-space sweep: one ``SweepPoint`` per grid point (first axis
    slowest).

    Attributes
    ----------
    axes : tuple of Axis
        The grid axes (``.key``, ``.values``).
    points : tuple of tuple
        The values of every point, in the order of ``results``.
    results : tuple of SweepPoint
        ``.status`` (a ``PointStatus``), ``.mu``, ``.reason``,
        ``.certificate``, ``.metrics``.
    base : Config or None
        The base experiment (for report.html).
    verdicts : tuple
        What a study concluded from this sweep, one object with ``.line()`` each (the tuning
        study's ``Verdict``, attached by ``slipbench.studies.tuning.judged``, as
        :func:`slipbench.sweep` does): ``verdict.md``, report.html's "Tuning verdict" and the
        command's ``verdict:`` lines.  Empty: none (a sweep made by
        ``slipbench.experiments.sweep.sweep_grid`` alone).
    tuned : tuple of str
        The controllers whose designs the study tunes: ``tuning_frontier.png`` plots each of
        their certified designs against the other controllers; empty: no such figure.
    """

    axes: tuple
    points: tuple[tuple, ...]
    results: tuple
    base: Config | None = None
    verdicts: tuple = ()
    tuned: tuple[str, ...] = ()

    def to_csv(self) -> str:
        """``sweep.csv`` (see docs/guide/sweeps.md)."""
        return rows_to_csv(self.axes, self.points, self.results)

    def labels(self) -> list[str]:
        """``key=value, ...`` of every point."""
        return [point_label(self.axes, values) for values in self.points]

    def _repr_markdown_(self) -> str:
        lines = ["| point | status | mu | reason |", "|---|---|---|---|"]
        for label, r in zip(self.labels(), self.results, strict=True):
            mu = "" if r.mu is None or r.status != "certified" else f"{r.mu:.6g}"
            lines.append(f"| {label} | {r.status.value} | {mu} | {r.reason} |")
        return "\n".join(lines) + "\n"

    def write(
        self, out_dir: Path | str, *, metric: str = "mu", report: str | None = None
    ) -> list[Path]:
        """Write sweep.csv, sweep.parquet (when pyarrow is installed), the figures,
        verdict.md (the :attr:`verdicts`) and (with ``report``, the command line it records)
        report.html, each atomically (``slipbench.experiments.sweep.write_sweep``)."""
        written = write_sweep(
            Path(out_dir),
            self.axes,
            self.points,
            self.results,
            metric,
            verdicts=self.verdicts,
            tuned=self.tuned,
        )
        if report is not None:
            figures = [p for p in written if p.suffix == ".png"]
            written.append(self.write_report(out_dir, figures, report))
        return written

    def plot(self, out_dir: Path | str, *, metric: str = "mu") -> list[Path]:
        """Write the sweep's figures of ``metric`` (``mu``, a certificate or timing column, or
        ``controller.metric``) and, when the sweep compared the :attr:`tuned` designs, the
        tuning frontier into ``out_dir``; returns their paths."""
        out = Path(out_dir)
        _check_figure_metric(metric)
        figures, frontier = _figures(out, self.axes, self.results, metric, self.tuned)
        return figures + ([frontier] if frontier is not None else [])

    def write_report(self, out_dir: Path | str, figures=(), command: str = "") -> Path:
        """Write ``report.html`` (one self-contained file, with ``figures`` inlined and the
        ``command`` that made it) into ``out_dir``; returns its path."""
        from slipbench.report.html import sweep_report

        page = sweep_report(self, self.base, list(figures), command)
        return write_text(Path(out_dir) / "report.html", page)


# ----------------------------------------------------------------------------- one point

#: One compiled problem (40) per formulation and process: re-solved for every point (DPP).
_PROBLEMS: dict = {}


def _problem(formulation: str, fixed: bool = False):
    if (formulation, fixed) not in _PROBLEMS:
        from slipbench.design.formulation import Problem40

        _PROBLEMS[formulation, fixed] = Problem40(formulation=formulation, fixed=fixed)
    return _PROBLEMS[formulation, fixed]


def evaluate_point(config: Config, compare: CompareRequest | None) -> SweepPoint:
    """Synthesise, certify and (with ``compare``) simulate one grid point.

    Parameters
    ----------
    config : Config
        The point's validated config.
    compare : CompareRequest or None
        Run the Monte Carlo compare on a certified point.

    Returns
    -------
    SweepPoint
        Never raises for a design problem: that is the point's status.
    """
    from slipbench.design.spec import eta_bar
    from slipbench.design.synthesis import synthesize
    from slipbench.experiments.prepare import prepare

    t0 = time.perf_counter()

    def done(point: SweepPoint) -> SweepPoint:
        return replace(point, timings={**point.timings, "point_s": time.perf_counter() - t0})

    try:
        prep = prepare(config, None if compare is None else compare.controllers)
    except DesignRefused as exc:
        hi = config.design.slip[1]
        eb = eta_bar(config.robot.max_wheel_speed, config.design.wheel_speed_ref[1], hi)
        return done(SweepPoint(PointStatus.REFUSED, str(exc), eta_bar=eb if hi < 1 else None))
    eb = prep.spec.eta_bar
    try:
        result = synthesize(
            prep.spec,
            config.design.solver,
            problem=_problem(prep.spec.formulation),
            solver_options=config.design.solver_options,
        )
    except DesignInfeasible as exc:
        return done(SweepPoint(PointStatus.INFEASIBLE, exc.hint or str(exc), eta_bar=eb))
    except SolverFailed as exc:
        return done(SweepPoint(PointStatus.SOLVER_FAILED, str(exc), eta_bar=eb))
    cert = result.certificate
    solved = {
        "mu": result.mu,
        "eta_bar": eb,
        "certificate": {k: getattr(cert, k) for k in CERT_COLUMNS},
        "timings": {k: getattr(result, k) for k in TIMING_COLUMNS[:-1]},
    }
    if not cert.passed:
        return done(SweepPoint(PointStatus.UNCERTIFIED, cert.failures[0], **solved))
    metrics: dict[str, dict[str, float]] = {}
    if compare is not None:
        from slipbench.experiments.compare import simulate_compare
        from slipbench.experiments.obtain import certified_gains

        try:
            gains = certified_gains(prep, result)
        except DesignUncertified as exc:  # pragma: no cover - cert.passed was checked above
            return done(SweepPoint(PointStatus.UNCERTIFIED, str(exc), **solved))
        unscheduled = set(registry.names(certified="unscheduled")) & set(prep.controllers)
        if unscheduled:  # the unscheduled design of the same point
            from slipbench.experiments.obtain import solve_fixed

            fixed = solve_fixed(
                prep.spec,
                config.design.solver,
                config.design.solver_options,
                problem=_problem(prep.spec.formulation, fixed=True),
            )
            gains = replace(gains, fixed=fixed)
        cmp = simulate_compare(prep, gains, compare.mc)
        metrics = {c: {m: s.mean for m, s in t.items()} for c, t in cmp.summaries.items()}
        for name in unscheduled & set(metrics):  # its certified bound beside its metrics
            metrics[name]["mu"] = gains.fixed.mu
    return done(SweepPoint(PointStatus.CERTIFIED, metrics=metrics, **solved))


# ----------------------------------------------------------------------------- every point


def _read_cached(path: Path) -> SweepPoint | None:
    try:
        return SweepPoint.from_json(json.loads(path.read_text(encoding="utf-8")), cached=True)
    except (OSError, ValueError, KeyError, TypeError):
        return None  # unreadable or of an older form: recompute (and overwrite)


def base_config(
    config: Config | Path | str, overrides: Mapping[str, Any] | Sequence[str] | None = None
) -> tuple[dict[str, Any], Config]:
    """The base experiment of a sweep as the raw mapping its points are made from and as a
    validated config: ``config`` (a path is read once) with ``overrides`` (as ``--set``)."""
    from slipbench.config import read_yaml

    if isinstance(config, Config):
        raw, source = config.model_dump(mode="json"), config.name
    else:
        raw, source = read_yaml(Path(config)), str(config)
    raw = apply_overrides(raw, overrides)
    base = config if isinstance(config, Config) and not overrides else parse_config(raw, source)
    return raw, base


def sweep_grid(
    raw: Mapping[str, Any],
    base: Config,
    axes: Sequence[Axis],
    compare: CompareRequest | None = None,
    executor: Executor | None = None,
    *,
    cache: Path | str = Path("artifacts/sweeps"),
    force: bool = False,
    on_result: Callable[[int, SweepPoint, str], None] | None = None,
    metric: str = "mu",
) -> SweepResult:
    """The sweep of the base experiment (``raw`` and ``base``: :func:`base_config`) over the
    checked ``axes`` (:func:`parse_grid`), with ``compare`` on every certified point, on
    ``executor`` (default: a local Dask cluster, ``Executor.of(command="sweep")``).

    ``metric`` (what the figure will show) and the memory of ``compare`` on every point are
    checked, and every point's config validated, before any work; then :func:`run_sweep`.
    """
    check_metric(metric, compare.controllers if compare is not None else ())
    if compare is not None:
        from slipbench.closedloop.trajectories import time_grid
        from slipbench.experiments.memory import check_budget

        steps = time_grid(base.trajectory.duration, base.sample_time).size
        points = math.prod(len(a.values) for a in axes)
        check_budget(compare.runs, steps, len(compare.controllers), points, "sweep --compare")
    configs = point_configs(raw, axes)
    results = run_sweep(
        configs, compare, cache=Path(cache), force=force, executor=executor, on_result=on_result
    )
    return SweepResult(tuple(axes), tuple(grid_points(axes)), tuple(results), base)


def run_sweep(
    configs: Sequence[Config],
    compare: CompareRequest | None,
    *,
    cache: Path,
    force: bool = False,
    executor: Executor | None = None,
    on_result: Callable[[int, SweepPoint, str], None] | None = None,
) -> list[SweepPoint]:
    """Evaluate every point (from the cache where possible); results in point order.

    Each point's result is cached as ``<cache>/<key>.json`` (:func:`cache_key`) as soon as it
    arrives, so an interrupted or extended sweep computes only new points.

    Parameters
    ----------
    configs
        The grid points (validated configs).
    compare
        What to run on certified points, or None.
    cache
        Directory of cached point results.
    force
        Recompute every point.
    executor
        Where the points run (default: a new LocalCluster of one worker per core); see
        :class:`~slipbench.experiments.requests.Executor`.
    on_result
        Called as ``on_result(index, result, source)`` with source ``cached``, ``computed`` or
        ``failed``.
    """
    executor = Executor.of(command="sweep") if executor is None else executor
    cache = Path(cache)
    keys = [cache_key(c, compare) for c in configs]
    results: list[SweepPoint | None] = [None] * len(configs)
    todo = []
    for i, key in enumerate(keys):
        hit = None if force else _read_cached(cache / f"{key}.json")
        if hit is not None:
            results[i] = hit
            if on_result:
                on_result(i, hit, "cached")
        else:
            todo.append(i)

    def done(k: int, res: SweepPoint) -> None:
        i = todo[k]
        write_text(cache / f"{keys[i]}.json", json_text(res.to_json(), sort_keys=True) + "\n")
        results[i] = res
        if on_result:
            on_result(i, res, "computed" if res.status == "certified" else "failed")

    if todo:
        args = [(configs[i], compare) for i in todo]
        map_tasks(evaluate_point, args, executor.scheduler, executor.workers, done)
    return [r for r in results if r is not None]


# ----------------------------------------------------------------------------- table


def rows_to_csv(
    axes: Sequence[Axis], points: Sequence[tuple], results: Sequence[SweepPoint]
) -> str:
    """``sweep.csv``: axis values, status, reason, mu, eta_bar, margins, timings, metrics."""
    import csv
    import io

    metric_cols = sorted({f"{c}.{m}" for r in results for c, t in r.metrics.items() for m in t})
    columns = ["status", "reason", "cached", "mu", "eta_bar", *CERT_COLUMNS, *TIMING_COLUMNS]
    columns += metric_cols
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([a.key for a in axes] + columns)
    for values, r in zip(points, results, strict=True):
        row = r.row()
        w.writerow([csv_cell(v) for v in (*values, *(row.get(k) for k in columns))])
    return buf.getvalue()


def _write_parquet(csv_path: Path, target: Path) -> Path | None:
    """``sweep.parquet`` from ``sweep.csv``, atomically; None when pyarrow is not installed."""
    try:
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq
    except ImportError:
        return None
    table = pacsv.read_csv(csv_path)
    with atomic_path(target) as tmp:
        pq.write_table(table, tmp)
    return target


def write_sweep(
    out: Path,
    axes: Sequence[Axis],
    points: Sequence[tuple],
    results: Sequence[SweepPoint],
    metric: str = "mu",
    *,
    verdicts: Sequence = (),
    tuned: Sequence[str] = (),
) -> list[Path]:
    """Write sweep.csv, sweep.parquet (when pyarrow is installed), the figures (the tuning
    frontier of the ``tuned`` controllers among them) and, when there are ``verdicts`` (objects
    with ``.line()``), verdict.md into ``out``, each file atomically; returns the paths
    written."""
    out = Path(out)
    _check_figure_metric(metric)
    written = [write_text(out / "sweep.csv", rows_to_csv(axes, points, results))]
    parquet = _write_parquet(written[0], out / "sweep.parquet")
    if parquet is not None:
        written.append(parquet)
    figures, frontier = _figures(out, axes, results, metric, tuned)
    written += figures
    if verdicts:
        text = "".join(f"- {v.line()}\n" for v in verdicts)
        written.append(write_text(out / "verdict.md", text))
    return written + ([frontier] if frontier is not None else [])


def _check_figure_metric(metric: str) -> None:
    from slipbench.closedloop.metrics import METRICS

    if metric.partition(".")[2] not in METRICS:  # controller.metric: checked by the sweep
        check_metric(metric)


def _figures(
    out: Path,
    axes: Sequence[Axis],
    results: Sequence[SweepPoint],
    metric: str,
    tuned: Sequence[str],
) -> tuple[list[Path], Path | None]:
    """The sweep figures of ``metric`` and the tuning frontier of the ``tuned`` controllers
    (None: nothing to draw)."""
    from slipbench.report.sweep_figures import plot_sweep, plot_tuning_frontier

    rows = [r.row() for r in results]
    plain_axes = [(a.key, a.values, [a.label(v) for v in a.values]) for a in axes]
    frontier = plot_tuning_frontier(out, rows, tuned=tuned) if tuned else None
    return plot_sweep(out, plain_axes, rows, metric), frontier
