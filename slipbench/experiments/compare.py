"""Run the registered controllers of a prepared experiment on shared noise, and summarise.

:func:`run_compare` is the pipeline of ``slipbench compare`` and :func:`slipbench.compare`: the
typed requests (:mod:`slipbench.experiments.requests`, checked when they were made) go in
unchanged, the memory budget and a recorded log are checked, then the gains are obtained (the
first step that may solve or write) and :func:`simulate_compare` runs.  No printing here: a
:class:`CompareResult` carries its own views (the metrics rows, a Markdown table for Jupyter,
:meth:`CompareResult.to_json`, :meth:`CompareResult.write` for the files ``slipbench compare``
writes, :meth:`CompareResult.write_bag`, :meth:`CompareResult.plot`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.bands import BandAccumulator, Bands, exact_bands, histograms
from slipbench.closedloop.controllers import make_controller, registry
from slipbench.closedloop.controllers.base import ControllerContext
from slipbench.closedloop.metrics import Summary, per_run_metrics, summarize_runs
from slipbench.closedloop.simulate import Scenario, simulate
from slipbench.closedloop.traces import Traces, first_runs
from slipbench.design.gains import CertifiedGains
from slipbench.errors import UsageError
from slipbench.experiments.memory import CHUNK_RUNS, check_budget, memory_message
from slipbench.experiments.parallel import map_tasks, worker_count
from slipbench.experiments.prepare import Prepared
from slipbench.experiments.requests import BagOutput, Executor, LogInput, MonteCarlo, Record

__all__ = [
    "CompareResult",
    "MetricRow",
    "metrics_json",
    "run_compare",
    "simulate_compare",
    "unavailable",
]


class MetricRow(NamedTuple):
    """One row of ``metrics.csv``: a metric of a controller over the runs that finished."""

    controller: str
    metric: str
    mean: float
    std: float
    ci95_low: float
    ci95_high: float
    runs: int


@dataclass(frozen=True, eq=False)
class CompareResult:
    """Traces, per-run metrics and summaries of each controller on the same runs.

    Attributes
    ----------
    prepared : Prepared
        The experiment that was run.
    gains : CertifiedGains
        The design the LMI controllers used.
    traces : dict of str to Traces
        Per controller, every run up to ``CHUNK_RUNS`` runs; beyond, the first
        :data:`~slipbench.api.KEEP_TRACES` (memory); the first ``Record.traces`` if the
        compare was given one.
    per_run : dict of str to dict of str to (runs,) arrays
        Per controller and metric (``slipbench.closedloop.metrics.METRICS``, and
        ``PHYSICS_METRICS`` on a physical plant).
    summaries : dict of str to dict of str to Summary
        Mean, std and 95 % t-interval over the runs that did not diverge.
    runs, seed : int
        Monte Carlo runs and root seed.
    bands : dict of str to Bands
        Per controller, the figures' median and 5-95 % bands over every run (empty when
        the compare was given ``Record(bands=False)``).
    gains_note : str
        How the gains were obtained (e.g. synthesised first), for the caller to print.
    left_out : dict of str to str
        Controllers asked for but not run, and why (``lmi_fixed`` without a certified
        unscheduled design).
    logs : dict of str to str
        Recorded runs added as columns (label -> file), see :meth:`with_log`.
    log_warnings : tuple of str
        What the recorded runs' time columns say against the config, one line each (see
        ``slipbench.experiments.score.timing_warnings``), for the caller to print.
    """

    prepared: Prepared
    gains: CertifiedGains
    traces: dict[str, Traces]
    per_run: dict[str, dict[str, NDArray]]
    summaries: dict[str, dict[str, Summary]]
    runs: int
    seed: int
    bands: dict[str, Bands]
    gains_note: str = ""
    left_out: dict[str, str] = field(default_factory=dict)
    logs: dict[str, str] = field(default_factory=dict)
    log_warnings: tuple[str, ...] = ()

    @property
    def scenario(self) -> Scenario:
        """The arrays the closed loops ran on (everything but the controller), from ``prepared``."""
        return self.prepared.scenario

    @property
    def metrics(self) -> tuple[MetricRow, ...]:
        """Rows ``controller, metric, mean, std, ci95_low, ci95_high, runs`` as in metrics.csv
        (``pandas.DataFrame(result.metrics)`` makes a data frame of them)."""
        from slipbench.report.tables import metric_names

        names = metric_names(self.summaries)
        return tuple(
            MetricRow(c, m, *(getattr(table[m], k) for k in MetricRow._fields[2:]))
            for c, table in self.summaries.items()
            for m in names
            if m in table
        )

    @property
    def title(self) -> str:
        """One line naming the experiment, its runs, seed and mu (the figures' title)."""
        head = f"{self.prepared.name}: {self.runs} runs, seed {self.seed}, mu = {self.gains.mu:.6g}"
        fixed = _mu_fixed(self.gains)
        for name in registry.names(certified="unscheduled"):
            if fixed is not None and name in self.summaries:
                head += f" ({name}: mu = {fixed:.6g})"
        return head

    def table(self, title: str | None = None) -> str:
        """The Markdown table ``compare`` prints (metrics as rows, controllers as columns)."""
        from slipbench.report.tables import metrics_markdown, plant_line

        heads = [plant_line(self.scenario.physics), *self.estimator_lines()]
        head = "\n\n".join(h for h in heads if h is not None) or None
        return metrics_markdown(self.summaries, title or self.title, head)

    @property
    def slip_tolerance(self) -> float:
        """delta* [-] the estimator's bound was held to (the design's
        ``slip_error_tolerated``); ``inf`` for the oracle."""
        if self.scenario.estimator is None:
            return float("inf")
        return float(self.gains.slip_error_tolerated)

    def estimator_lines(self) -> tuple[str, ...]:
        """The line naming the slip estimator that ran and its bound (none for the oracle);
        see ``slipbench.experiments.estimate_bound``."""
        from slipbench.experiments.estimate_bound import estimator_lines

        return estimator_lines(self.scenario, self.slip_tolerance)

    def bound_advice(self):
        """A ``design.slip_estimate_error`` from the estimator's bound over the runs kept
        (``BoundAdvice``), None for the oracle."""
        from slipbench.experiments.estimate_bound import advise_bound

        if self.scenario.estimator is None:
            return None
        return advise_bound(self.traces, self.slip_tolerance, self.prepared.spec.slip_bounds)

    def _repr_markdown_(self) -> str:
        return self.table()

    def with_log(
        self, label: str, values: dict, source: str, warnings: tuple[str, ...] = ()
    ) -> CompareResult:
        """The same result with a scored log (``slipbench.experiments.score.score_log``)
        as one more column of the tables (one run, no interval; n/a where not available) and
        its ``warnings`` added to ``log_warnings``."""
        from dataclasses import replace

        from slipbench.experiments.score import summaries_of

        if label in self.summaries:
            msg = f"--log-label {label!r} is already a controller of this compare; choose another"
            raise UsageError(msg)
        return replace(
            self,
            summaries={**self.summaries, label: summaries_of(values)},
            logs={**self.logs, label: source},
            log_warnings=(*self.log_warnings, *warnings),
        )

    def initial_error(self) -> dict:
        """Where e(0) lies: inside Psi (39)? inside the invariant ellipsoid e'Pe <= 1?"""
        e0 = np.asarray(self.scenario.initial_error, dtype=float)
        psi = np.asarray(self.prepared.spec.performance_box, dtype=float)
        level = float(e0 @ self.gains.P @ e0)
        return {
            "value": e0.tolist(),
            "inside_psi": bool(np.all(np.abs(e0) <= psi)),
            "ellipsoid_level": level,
            "inside_ellipsoid": bool(level <= 1.0),
        }

    def initial_error_warning(self) -> str | None:
        """One line when e(0) is outside Psi or the ellipsoid (the guarantee does not cover it)."""
        info = self.initial_error()
        if info["inside_psi"] and info["inside_ellipsoid"]:
            return None
        where = []
        if not info["inside_psi"]:
            psi = ", ".join(f"{v:g}" for v in self.prepared.spec.performance_box)
            where.append(f"outside Psi (design.performance_box [{psi}])")
        if not info["inside_ellipsoid"]:
            where.append(
                f"outside the invariant ellipsoid (e'Pe = {info['ellipsoid_level']:.3g} > 1)"
            )
        e0 = ", ".join(f"{v:g}" for v in info["value"])
        return (
            f"simulation.initial_error [{e0}] is {' and '.join(where)}: the certified bound mu "
            "does not cover these runs"
        )

    def clip_warnings(self) -> tuple[str, ...]:
        """One line per slip-aware controller whose slip estimate was clipped into the design
        range in more than half of its samples (its law is biased); see
        ``slipbench.experiments.slip_range.clip_warnings``."""
        from slipbench.experiments.slip_range import clip_warnings

        return clip_warnings(self.summaries, self.prepared.spec.slip_bounds)

    def to_json(self) -> dict:
        """The object of ``metrics.json`` (and of ``slipbench compare --json``): the label,
        provenance (:meth:`meta`), units and every summary; a non-finite number is written as
        null."""
        from slipbench.report.tables import metrics_document

        return metrics_document(self.summaries, self.meta())

    def meta(self) -> dict:
        """What ``metrics.json`` records besides the numbers (and the physical plant, for
        its runs: ``slipbench.report.tables.plant_meta``)."""
        from slipbench.report.tables import plant_meta

        g = self.gains
        return {
            **plant_meta(self.scenario.physics),
            **self._estimator_meta(),
            "logs": dict(self.logs),
            "left_out": dict(self.left_out),
            "slip_clip_warnings": list(self.clip_warnings()),
            "mu_fixed": _mu_fixed(self.gains),
            "initial_error": self.initial_error(),
            "config": self.prepared.name,
            "runs": self.runs,
            "seed": self.seed,
            "config_sha256": self.prepared.config_sha256,
            "engine": {name: tr.engine for name, tr in self.traces.items()},
            "artifact": {
                "path": None if g.path is None else str(g.path),
                "mu": g.mu,
                "status": g.status,
                "certificate_passed": bool(g.certificate.passed),
            },
        }

    def _estimator_meta(self) -> dict:
        """What ``metrics.json`` records of a slip estimator (empty for the oracle)."""
        import dataclasses

        from slipbench.closedloop.estimators.sensing import GUARANTEED, name_of

        est = self.scenario.estimator
        if est is None:
            return {}
        advice = self.bound_advice()
        name = name_of(est)
        return {
            "estimator": {
                "name": name,
                "parameters": dataclasses.asdict(est),
                "bound_guaranteed": GUARANTEED[name],
                "slip_tolerance": self.slip_tolerance,
                "advice": None if advice is None else {**vars(advice), "line": advice.line()},
            }
        }

    def write(
        self,
        out_dir: Path | str,
        *,
        plots: bool = True,
        title: str | None = None,
        pool=None,
        report: str | None = None,
    ) -> list[Path]:
        """Write metrics.csv/.md/.json, per_run.csv, (with ``plots``) the PNG figures and (with
        ``report``, the command line it records; ``""`` for none) report.html.

        ``pool``: a ``slipbench.report.figures.FigurePool`` drawing the figures in its
        processes while the tables are written.  Every file is written atomically; returns the
        list of paths written.
        """
        from slipbench.io import write_text
        from slipbench.report import tables

        out = Path(out_dir)
        figures = self._draw(out, pool) if plots else None  # started first: drawn meanwhile
        written = [
            write_text(out / "metrics.csv", tables.metrics_csv(self.summaries)),
            write_text(out / "metrics.md", self.table(title)),
            write_text(out / "metrics.json", tables.metrics_json(self.summaries, self.meta())),
            write_text(out / "per_run.csv", tables.per_run_csv_pieces(self.per_run)),
        ]
        if figures is not None:
            written += figures()
        if report is not None:
            written.append(
                self.write_report(out, [p for p in written if p.suffix == ".png"], report)
            )
        return written

    def write_report(self, out_dir: Path | str, figures=(), command: str = "") -> Path:
        """Write ``report.html`` (one self-contained file, with ``figures`` inlined and the
        ``command`` that made it) into ``out_dir``; returns its path."""
        from slipbench.io import write_text
        from slipbench.report.html import compare_report

        page = compare_report(self, list(figures), command)
        return write_text(Path(out_dir) / "report.html", page)

    def write_bag(
        self, path: Path | str | BagOutput, *, storage: str | None = None, force: bool = False
    ) -> Path:
        """Write the first :data:`~slipbench.api.KEEP_TRACES` runs (or fewer, as many as were
        kept) of every controller as a ROS 2 bag (``slipbench.bags.write``), all or nothing;
        returns the rosbag2 directory.

        ``path`` is a :class:`~slipbench.api.BagOutput` (checked before the runs), or a path:
        one ending in ``.mcap`` or ``.db3`` names the directory without the suffix
        (``out/run.mcap`` writes ``out/run/run.mcap`` and ``out/run/metadata.yaml``);
        ``storage`` is ``"mcap"`` (default) or ``"sqlite3"``; an existing bag is replaced only
        with ``force``.  The target is checked again here (it may have appeared meanwhile).
        """
        from slipbench import __version__
        from slipbench.bags import write_bag

        if isinstance(path, BagOutput):
            if storage is not None or force:
                msg = "storage and force are in the BagOutput given; give them there only"
                raise UsageError(msg)
            path, storage, force = path.path, path.storage, path.force
        prep = self.prepared
        bag = BagOutput.of(
            path, storage, force=force, config=prep.config
        )  # again: it may exist now
        target, storage = bag.path, bag.storage
        metadata = {
            "config": prep.source or prep.name,
            "config_name": prep.name,
            "config_sha256": prep.config_sha256,
            "seed": self.seed,
            "slipbench_version": __version__,
            "runs_simulated": self.runs,
            "mu": self.gains.mu,
            "engine": {name: tr.engine for name, tr in self.traces.items()},
        }
        wheel_radius = prep.config.robot.wheel_radius
        write_bag(
            target,
            self.traces,
            wheel_base=self.scenario.wheel_base,
            metadata=metadata,
            storage=storage,
            wheel_radius=wheel_radius,
            runs=KEEP_TRACES,
            replace=force,
        )
        return target

    def plot(self, out_dir: Path | str, *, pool=None) -> list[Path]:
        """Write the PNG figures into ``out_dir`` (in ``pool``'s processes if given, a
        ``slipbench.report.figures.FigurePool``); returns their paths."""
        return self._draw(Path(out_dir), pool)()

    def _draw(self, out: Path, pool):
        """Start drawing the figures; returns a function that waits for their paths."""
        from slipbench.report.figures import FigurePool, figure_jobs

        if not self.bands:
            msg = "this compare computed no bands (bands=False): it has no figures to draw"
            raise UsageError(msg)
        spec = self.prepared.spec
        jobs = figure_jobs(
            out,
            self.traces,
            self.bands,
            P=self.gains.P,
            error_max=spec.error_max,
            performance_box=spec.performance_box,
            slip_bounds=spec.slip_bounds,
            max_wheel_speed=spec.max_wheel_speed,
        )
        return (pool if pool is not None else FigurePool(processes=1)).draw(jobs)


def _mu_fixed(gains: CertifiedGains) -> float | None:
    fixed = gains.fixed
    return float(fixed.mu) if fixed is not None and fixed.certified else None


def simulate_chunk(
    prep: Prepared,
    gains: CertifiedGains,
    seed: int,
    first: int,
    runs: int,
    on_step: Callable[[str, int], None] | None = None,
    sink: Callable[[str, Traces], Traces | None] | None = None,
    keep: int | None = None,
    job_steps: int | None = None,
) -> tuple[dict[str, Traces], dict[str, dict[str, NDArray]]]:
    """Traces and per-run metrics of runs ``first .. first + runs - 1`` of every controller
    (the function a Dask worker runs for one chunk of a Monte Carlo compare).

    With ``sink``, each controller's traces are handed to ``sink(name, traces)`` as soon as
    they exist and only what it returns is kept (None: nothing), so one controller's traces are
    in memory at a time.  ``keep``: the simulation records the traces of the first ``keep``
    runs only (default: all; every run is scored either way).  ``job_steps``: the robot-steps
    of the whole compare (runs x steps x controllers), what the engine is chosen by
    (:func:`~slipbench.closedloop.engine.policy.resolve`; default this chunk's), so every
    chunk and controller of a compare runs on the same engine.
    """
    from slipbench.experiments.estimate_bound import metric_spec_of

    sc = prep.scenario
    context = ControllerContext.from_gains(gains)
    metric_spec = metric_spec_of(prep, gains)
    traces, per_run = {}, {}
    if job_steps is None:
        job_steps = runs * sc.steps * len(prep.controllers)
    for name, params in prep.controllers.items():
        ctrl = make_controller(name, params, context)
        step = (lambda k, name=name: on_step(name, k)) if on_step is not None else None
        # the same counter-based noise for every controller (run i's numbers are a function
        # of seed and i): the kernel computes it in its loop, the numpy loop draws it
        tr = simulate(
            sc,
            ctrl,
            runs,
            seed,
            on_step=step,
            metric_spec=metric_spec,
            first=first,
            keep=keep,
            job_steps=job_steps,
        )
        per_run[name] = per_run_metrics(tr, metric_spec)
        kept = tr if sink is None else sink(name, tr)
        del tr
        if kept is not None:
            traces[name] = kept
    return traces, per_run


#: Runs whose full traces a compare in chunks keeps for the caller (figures show run 0).
KEEP_TRACES = 20


def _chunk_summary(prep, gains, seed, first, runs, bins, job):
    """Per-run metrics and the band histograms of one chunk (the traces are dropped here;
    ``bins`` None: no bands, and no traces are recorded) of a job of ``job`` robot-steps."""
    hists = {}

    def sink(name, tr):
        hists[name] = histograms(bins[name], tr)

    if bins is None:
        _, per_run = simulate_chunk(prep, gains, seed, first, runs, keep=0, job_steps=job)
    else:
        _, per_run = simulate_chunk(prep, gains, seed, first, runs, sink=sink, job_steps=job)
    return per_run, hists


def run_compare(
    prep: Prepared,
    gains: CertifiedGains | Path | str | None = None,
    mc: MonteCarlo | None = None,
    record: Record | None = None,
    executor: Executor | None = None,
    *,
    log: LogInput | None = None,
    on_step: Callable[[str, int], None] | None = None,
) -> CompareResult:
    """The compare of ``prep``: its controllers on the same ``mc`` runs, summarised.

    The requests were checked when they were made (``mc`` default: the config's
    ``simulation.runs`` and ``seed``; ``record`` default :class:`Record`; ``executor`` default in
    this process); here the memory budget is checked and ``log`` read, then ``gains`` are
    obtained (:func:`~slipbench.experiments.obtain.obtain_gains`, the first step that may solve
    or write), the runs simulated (:func:`simulate_compare`) and the log scored as one more
    column (:meth:`CompareResult.with_log`).

    Raises
    ------
    UsageError
        When the runs would not fit in memory or time (before any work), or ran out of memory.
    """
    from slipbench.experiments.obtain import obtain_gains
    from slipbench.experiments.score import scored_log

    mc = MonteCarlo.of(prep.config) if mc is None else mc
    check_budget(mc.runs, prep.scenario.steps, len(prep.controllers))
    table = None if log is None else log.read(prep.config)
    certified, note = obtain_gains(prep, gains)  # the first step that may solve or write
    scored = None if table is None else scored_log(prep, certified, table)
    try:
        result = simulate_compare(
            prep, certified, mc, record, executor, on_step=on_step, gains_note=note
        )
    except MemoryError:
        raise UsageError(memory_message(prep, mc.runs)) from None
    if scored is not None:
        result = result.with_log(log.name, scored[0], str(log.path), scored[1])
    return result


def simulate_compare(
    prep: Prepared,
    gains: CertifiedGains,
    mc: MonteCarlo,
    record: Record | None = None,
    executor: Executor | None = None,
    *,
    on_step: Callable[[str, int], None] | None = None,
    gains_note: str = "",
) -> CompareResult:
    """Simulate every controller of ``prep`` on the same ``mc`` noise draws and summarise.

    ``executor`` (default: in this process): in process, up to ``CHUNK_RUNS`` runs in one
    chunk, more in chunks of that size; on Dask (``"local"``, a new LocalCluster of
    ``executor.workers``, or a scheduler address) the runs are split into chunks of
    ``executor.chunk`` runs (default: runs / (4 x workers)) evaluated on the cluster.  The
    per-run metrics are merged in run order, so the summaries equal the serial ones (timings
    aside).  In chunks the traces kept are those of the first
    :data:`~slipbench.api.KEEP_TRACES` runs, and the figures' bands are streamed over every
    run (:class:`~slipbench.closedloop.bands.BandAccumulator`, binned); in a single chunk in
    process they are exact.

    ``record`` (default :class:`Record`): ``traces`` caps the runs whose full traces the result
    holds (a caller that draws the figures needs run 0 only: less memory, and without
    ``bands`` the simulation records no more than these); ``bands=False`` computes no bands
    (``result.bands`` is empty, nothing can be plotted).  Neither changes a metric.
    """
    record = Record() if record is None else record
    executor = Executor() if executor is None else executor
    runs, seed, keep, bands = mc.runs, mc.seed, record.traces, record.bands
    prep, left_out = _runnable(prep, gains)
    # the engine is chosen for the whole job (every controller and chunk), not per simulation
    job = runs * prep.scenario.steps * len(prep.controllers)
    if executor.in_process and runs <= CHUNK_RUNS:
        keep = runs if keep is None else min(keep, runs)
        traces, per_run, all_bands = _whole(prep, gains, runs, seed, job, on_step, keep, bands)
    elif executor.in_process:  # in chunks: memory O(runs), traces of KEEP_TRACES runs
        traces, per_run, all_bands = _chunked(prep, gains, runs, seed, job, on_step, keep, bands)
    else:
        traces, per_run, all_bands = _distributed(
            prep, gains, runs, seed, job, executor, on_step, keep, bands
        )
    summaries = {
        name: summarize_runs(m, np.asarray(m["diverged_fraction"]) > 0)
        for name, m in per_run.items()
    }
    return CompareResult(
        prep, gains, traces, per_run, summaries, runs, seed, all_bands, gains_note, left_out
    )


def metrics_json(result: CompareResult) -> str:
    """The text of ``metrics.json`` of a :class:`~slipbench.CompareResult` (its
    :meth:`~CompareResult.to_json` object: summaries and provenance).

    Examples
    --------
    >>> import json, slipbench
    >>> res = slipbench.compare("configs/paper.yaml", runs=2, controllers=["canudas"])
    >>> json.loads(slipbench.metrics_json(res))["runs"]
    2
    """
    from slipbench.report.tables import metrics_json as text

    return text(result.summaries, result.meta())


def unavailable(names, gains: CertifiedGains) -> dict[str, str]:
    """The controllers of ``names`` this design cannot run, and why: those of the unscheduled
    design (the registry's ``certified="unscheduled"``, ``lmi_fixed``) when it has no certified
    unscheduled gain (that the unscheduled problem is infeasible is itself the answer)."""
    ctx = ControllerContext.from_gains(gains)
    if ctx.fixed_gain is not None:
        return {}
    why = f"no certified unscheduled design ({ctx.fixed_status})"
    return {c: why for c in registry.names(certified="unscheduled") if c in names}


def _runnable(prep: Prepared, gains: CertifiedGains) -> tuple[Prepared, dict[str, str]]:
    """``prep`` without the controllers the design cannot run, and why they are left out."""
    from dataclasses import replace

    left_out = unavailable(prep.controllers, gains)
    if not left_out:
        return prep, {}
    if len(left_out) == len(prep.controllers):  # nothing left: the factory says why, raising
        name = next(iter(left_out))
        make_controller(name, prep.controllers[name], ControllerContext.from_gains(gains))
    kept = {k: v for k, v in prep.controllers.items() if k not in left_out}
    return replace(prep, controllers=kept), left_out


def _merge(parts: list[dict], names) -> dict:
    return {
        name: {m: np.concatenate([p[name][m] for p in parts]) for m in parts[0][name]}
        for name in names
    }


def _whole(prep, gains, runs, seed, job, on_step, keep, with_bands):
    """Every run in one chunk: exact bands, taken from each controller's full traces before
    they are cut to the first ``keep`` runs (one controller's full traces in memory at a
    time); without bands the simulation records ``keep`` runs only."""
    if not with_bands:
        traces, per_run = simulate_chunk(
            prep, gains, seed, 0, runs, on_step, keep=keep, job_steps=job
        )
        return traces, per_run, {}
    T, bands = prep.spec.sample_time, {}

    def sink(name, tr):
        bands[name] = exact_bands(tr, T)
        return tr if keep >= tr.runs else first_runs(tr, keep)

    traces, per_run = simulate_chunk(prep, gains, seed, 0, runs, on_step, sink=sink, job_steps=job)
    return traces, per_run, bands


def _first_chunk(prep, gains, seed, job, size, on_step, keep, with_bands):
    """The first chunk here: it fixes the band bins; the traces of its first ``keep``
    (default :data:`~slipbench.api.KEEP_TRACES`) runs are kept (figures, API)."""
    keep = min(KEEP_TRACES if keep is None else keep, size)
    if not with_bands:
        traces, per_run = simulate_chunk(
            prep, gains, seed, 0, size, on_step, keep=keep, job_steps=job
        )
        return traces, per_run, None
    accs = {}

    def sink(name, tr):
        accs[name] = BandAccumulator(tr, prep.spec.sample_time)
        return first_runs(tr, keep)

    traces, per_run = simulate_chunk(prep, gains, seed, 0, size, on_step, sink=sink, job_steps=job)
    return traces, per_run, accs


def _finish(traces, parts, accs, names):
    bands = {} if accs is None else {name: acc.bands() for name, acc in accs.items()}
    return traces, _merge(parts, names), bands


def _chunked(prep, gains, runs, seed, job, on_step, keep, with_bands):
    """In chunks of ``CHUNK_RUNS`` here; each chunk's metrics are copied into arrays of
    every run as it is done (no list of parts to concatenate: half the peak memory)."""
    traces, first, accs = _first_chunk(
        prep, gains, seed, job, CHUNK_RUNS, on_step, keep, with_bands
    )
    merged = {name: {m: _filled(v, runs) for m, v in t.items()} for name, t in first.items()}
    for start in range(CHUNK_RUNS, runs, CHUNK_RUNS):
        n = min(CHUNK_RUNS, runs - start)
        if accs is None:  # no bands: no traces recorded beyond the first chunk
            _, per_run = simulate_chunk(prep, gains, seed, start, n, keep=0, job_steps=job)
        else:
            _, per_run = simulate_chunk(
                prep,
                gains,
                seed,
                start,
                n,
                sink=lambda name, tr: accs[name].add(tr),
                job_steps=job,
            )
        for name, table in per_run.items():
            for m, v in table.items():
                merged[name][m][start : start + n] = v
    bands = {} if accs is None else {name: acc.bands() for name, acc in accs.items()}
    return traces, merged, bands


def _filled(first: NDArray, runs: int) -> NDArray:
    """An array of ``runs`` values of ``first``'s dtype, starting with ``first``."""
    out = np.empty(runs, dtype=np.asarray(first).dtype)
    out[: len(first)] = first
    return out


def _distributed(prep, gains, runs, seed, job, executor: Executor, on_step, keep, with_bands):
    size = executor.chunk or max(1, -(-runs // (4 * worker_count(executor.workers))))
    # the first chunk here (its traces draw the figures and fix the band bins, so it is not
    # smaller than CHUNK_RUNS if there are as many runs; it drives the progress display)
    first_size = min(runs, max(size, CHUNK_RUNS))
    starts = [0, *range(first_size, runs, size)]
    traces, first, accs = _first_chunk(
        prep, gains, seed, job, first_size, on_step, keep, with_bands
    )
    bins = None if accs is None else {name: acc.bins for name, acc in accs.items()}
    parts: dict[int, dict] = {0: first}

    def done(k: int, result: tuple) -> None:
        per_run, hists = result
        parts[starts[k + 1]] = per_run
        for name, h in hists.items():
            accs[name].merge(h, len(per_run[name]["rms_e_x"]))

    args = [(prep, gains, seed, a, min(size, runs - a), bins, job) for a in starts[1:]]
    if args:
        map_tasks(_chunk_summary, args, executor.scheduler, executor.workers, done)
    return _finish(traces, [parts[a] for a in starts], accs, prep.controllers)
