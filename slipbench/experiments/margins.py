"""Robustness margins of the controllers against the plant's imperfections (``slipbench margins``).

For each controller and each axis (one imperfection of :mod:`slipbench.closedloop.plant`, the
others ideal) the *margin* is the most severe value of the axis at which the controller still
passes the criterion: no run diverges and the criterion's metric stays within its bound
(default ``rms_e_y<=2x``: the mean RMS lateral error at most twice the controller's own value
on the ideal plant).  It is found like a gain margin, by a coarse scan of the axis in order of
severity and a bisection between the last passing and the first failing scanned value, every
evaluation on the *same* noise draws (one :func:`~slipbench.closedloop.simulate.run_noise` of
the root seed, handed to every controller and every plant).

The axes (``AXES``; "severity" grows along the scan):

``delay``
    ``robot.input_delay`` d [samples]: scan 0, 1, 2, 3, 5, 8, 13, 21, 34, 55 (below the run's
    length), bisection on integers: the margin is the largest d that passes.
``lag``
    ``robot.motor_time_constant`` tau [s]: scan 0, 0.5, 1, 2, 3, 5, 8, 13, 21, 34, 55 times T_m,
    bisection to 1/64 of the bracket: the largest tau that passes.
``accel``
    ``robot.max_wheel_accel`` a [m/s^2]: scan v^M / T_m (a ramp of v^M per sample, which never
    binds: the ideal plant) halved 12 times, bisection on log a: the margin is the **smallest**
    a that still passes.
``wheel_base``
    ``simulation.model_error.wheel_base`` eps [-]: scan 0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5,
    0.7, 0.9; a value passes when both +eps and -eps pass: the margin is the largest |eps|
    with both signs passing.
``wheel_radius``
    ``simulation.model_error.wheel_radius`` [eps, -eps] (the right wheel larger, the left
    smaller by the same share: the error that turns the robot most), same scan; a value
    passes when both [eps, -eps] and [-eps, eps] pass (the trajectory is not symmetric).

The metric of an evaluation of a two-sided axis is the worse of its two plants.  A margin is
*bounded* when some scanned value fails (else it is at least the last scanned value), and the
scan is *monotone* when no scanned value beyond the first failure passes (else the margin is the
first edge, and the result says so).  Every plant keeps the config's ``simulation.substeps``
(absent: 1, or 4 with lag, as :meth:`~slipbench.closedloop.plant.PlantModel.of` chooses; 20 on
the traction plant, :func:`~slipbench.experiments.prepare.substeps_of`) and
sets every other imperfection to the ideal, whatever the config says.  Simulation estimates
over the runs given, not certified bounds: the certificate covers the ideal plant only.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from slipbench.closedloop.metrics import METRICS, TIMING_METRICS
from slipbench.closedloop.plant import PlantModel
from slipbench.design.gains import CertifiedGains
from slipbench.errors import UsageError
from slipbench.experiments.prepare import Prepared, substeps_of
from slipbench.experiments.requests import Executor, MonteCarlo

__all__ = [
    "AXES",
    "CRITERION_METRICS",
    "DEFAULT_CRITERION",
    "Bracket",
    "Criterion",
    "Evaluation",
    "Margin",
    "MarginAxis",
    "MarginsResult",
    "find_margin",
    "margin_search",
    "parse_axes",
    "parse_criterion",
    "run_margins",
]

#: The metrics a criterion may bound: those of the closed loop; not ``diverged_fraction`` (no
#: run may diverge anyway) and not the wall time (:data:`TIMING_METRICS`: the margins would
#: depend on the machine's load).
CRITERION_METRICS = tuple(
    k for k in METRICS if k != "diverged_fraction" and k not in TIMING_METRICS
)
#: The default criterion (besides "no run diverges").
DEFAULT_CRITERION = "rms_e_y<=2x"
#: Bisection steps of a real-valued axis (the bracket shrinks to 1/2^steps of the scan step).
BISECT_STEPS = 6
_GRAMMAR = (
    "expected METRIC<=Kx (at most K times the ideal plant's value) or METRIC<=V (at most V, in "
    "the metric's unit), e.g. rms_e_y<=2x"
)
_CRITERION = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*<=\s*([0-9][0-9.eE+-]*)\s*(x?)\s*$")


@dataclass(frozen=True)
class Criterion:
    """What "passes" means: no run diverges and ``metric``'s mean over the runs is at most
    ``bound`` (times the controller's ideal-plant value when ``relative``)."""

    metric: str
    bound: float
    relative: bool

    @property
    def text(self) -> str:
        return f"{self.metric}<={self.bound:g}{'x' if self.relative else ''}"

    def limit(self, ideal: float) -> float:
        """The largest metric value that passes, given the ideal plant's."""
        return self.bound * ideal if self.relative else self.bound

    def describe(self) -> str:
        unit = METRICS[self.metric][0]
        what = (
            f"at most {self.bound:g} x its ideal-plant value"
            if self.relative
            else f"at most {self.bound:g} {unit}"
        )
        return f"no run diverges and the mean {self.metric} over the runs is {what}"


def parse_criterion(text: str | Criterion) -> Criterion:
    """``METRIC<=Kx`` (relative to the ideal plant) or ``METRIC<=V`` (absolute); METRIC one of
    :data:`CRITERION_METRICS` (the closed loop's metrics, not wall time), K and V finite and > 0.

    Raises
    ------
    UsageError
        For a malformed criterion, an unknown metric, or a bound that is not a positive number.
    """
    if isinstance(text, Criterion):
        return text
    m = _CRITERION.match(str(text))
    if m is None:
        msg = f"--criterion {str(text)[:60]!r}: {_GRAMMAR}"
        raise UsageError(msg)
    metric, number, rel = m.groups()
    if metric not in CRITERION_METRICS:
        known = ", ".join(CRITERION_METRICS)
        why = (
            f"{metric} is wall time (it depends on the machine's load, not on the plant)"
            if metric in TIMING_METRICS
            else f"unknown metric {metric!r}"
        )
        msg = f"--criterion {text!r}: {why}; expected one of {known}"
        raise UsageError(msg)
    try:
        bound = float(number)
    except ValueError:
        bound = math.nan
    if not (math.isfinite(bound) and bound > 0):
        msg = f"--criterion {text!r}: the bound must be a positive number; {_GRAMMAR}"
        raise UsageError(msg)
    return Criterion(metric, bound, bool(rel))


@dataclass(frozen=True)
class MarginAxis:
    """One imperfection scanned for a margin.

    Attributes
    ----------
    name, unit, key : str
        Axis name (``--axes``), the unit of its value, and the config key it sets.
    meaning : str
        What the margin is, one line (recorded in margins.md).
    integer : bool
        Integer values (bisection stops when the bracket is 1 wide).
    geometric : bool
        Bisection on the logarithm (a ramp).
    two_sided : bool
        A value passes when both signs pass.
    smallest : bool
        The margin is the smallest value that passes (severity grows as the value falls).
    """

    name: str
    unit: str
    key: str
    meaning: str
    integer: bool = False
    geometric: bool = False
    two_sided: bool = False
    smallest: bool = False

    def scan(self, sample_time: float, max_wheel_speed: float, steps: int) -> tuple[float, ...]:
        """The coarse scan, in order of severity (the first value is the ideal plant)."""
        if self.name == "delay":
            return tuple(float(d) for d in (0, 1, 2, 3, 5, 8, 13, 21, 34, 55) if d < steps)
        if self.name == "lag":
            return tuple(k * sample_time for k in (0, 0.5, 1, 2, 3, 5, 8, 13, 21, 34, 55))
        if self.name == "accel":
            return tuple(max_wheel_speed / sample_time / 2.0**k for k in range(13))
        return (0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9)

    def midpoint(self, lo: float, hi: float) -> float | None:
        """The next value between a passing ``lo`` and a failing ``hi`` (None: resolved)."""
        if self.integer:
            mid = float((int(lo) + int(hi)) // 2)
            return None if mid in (lo, hi) else mid
        mid = math.sqrt(lo * hi) if self.geometric else 0.5 * (lo + hi)
        return None if mid in (lo, hi) else mid

    def plants(self, value: float, substeps: int | None) -> tuple[PlantModel, ...]:
        """The plant(s) of ``value``: two for a two-sided axis (both signs), else one."""
        v = float(value)
        signs = (1.0, -1.0) if self.two_sided and v != 0.0 else (1.0,)
        out = []
        for s in signs:
            keys: dict[str, Any] = {"substeps": substeps}
            if self.name == "delay":
                keys["input_delay"] = int(v)
            elif self.name == "lag":
                keys["motor_time_constant"] = v
            elif self.name == "accel":
                keys["max_wheel_accel"] = v
            elif self.name == "wheel_base":
                keys["wheel_base_error"] = s * v
            else:
                keys["wheel_radius_error"] = (s * v, -s * v)
            out.append(PlantModel.of(**keys))
        return tuple(out)


#: The axes, in table order.
AXES: dict[str, MarginAxis] = {
    a.name: a
    for a in (
        MarginAxis(
            "delay",
            "samples",
            "robot.input_delay",
            "largest input delay d that passes",
            integer=True,
        ),
        MarginAxis(
            "lag", "s", "robot.motor_time_constant", "largest motor time constant tau that passes"
        ),
        MarginAxis(
            "accel",
            "m/s^2",
            "robot.max_wheel_accel",
            "SMALLEST wheel acceleration limit a that passes",
            geometric=True,
            smallest=True,
        ),
        MarginAxis(
            "wheel_base",
            "-",
            "simulation.model_error.wheel_base",
            "largest |eps_b| with +eps_b and -eps_b both passing",
            two_sided=True,
        ),
        MarginAxis(
            "wheel_radius",
            "-",
            "simulation.model_error.wheel_radius",
            "largest eps with [eps, -eps] and [-eps, eps] both passing",
            two_sided=True,
        ),
    )
}


def parse_axes(axes: Sequence[str] | str | None) -> tuple[str, ...]:
    """Axis names, checked (comma-separated text or a sequence; None: every axis).

    Raises
    ------
    UsageError
        For an unknown axis, an axis twice, or no axis at all.
    """
    if axes is None:
        return tuple(AXES)
    names = axes.split(",") if isinstance(axes, str) else list(axes)
    names = [str(n).strip() for n in names if str(n).strip()]
    known = ", ".join(AXES)
    if not names:
        msg = f"--axes: name at least one of {known}"
        raise UsageError(msg)
    for n in names:
        if n not in AXES:
            msg = f"--axes: unknown axis {n[:40]!r}; expected some of {known}"
            raise UsageError(msg)
    if len(set(names)) != len(names):
        msg = f"--axes: an axis is named twice ({','.join(names)[:80]})"
        raise UsageError(msg)
    return tuple(names)


@dataclass(frozen=True)
class Bracket:
    """Where a search ended: ``margin`` the most severe value known to pass (None: the first
    scanned value already fails), ``first_fail`` the least severe value known to fail (None:
    no value failed, the margin is only a lower bound of severity), and whether a scanned value
    beyond the first failure passed again (``monotone`` False)."""

    margin: float | None
    first_fail: float | None
    monotone: bool = True

    @property
    def bounded(self) -> bool:
        return self.first_fail is not None


Search = Generator[list[float], list[bool], Bracket]


def margin_search(axis: MarginAxis, scan: Sequence[float], steps: int = BISECT_STEPS) -> Search:
    """The search of one margin as a generator: it yields the values to evaluate (first the
    whole ``scan``, then one midpoint at a time) and is sent their pass/fail; it returns the
    :class:`Bracket` (so many searches can be run in rounds, each round one batch of work).

    The bisection keeps a passing ``lo`` and a failing ``hi`` (the last passing and the first
    failing scanned value) and stops when the axis says they are resolved (integers one
    apart) or after ``steps`` midpoints (real values).
    """
    scan = list(scan)
    passed = yield list(scan)
    first = next((i for i, ok in enumerate(passed) if not ok), None)
    if first is None:
        return Bracket(scan[-1], None)
    monotone = not any(passed[first:])
    if first == 0:
        return Bracket(None, scan[0], monotone)
    lo, hi = scan[first - 1], scan[first]
    for _ in range(10_000 if axis.integer else steps):
        mid = axis.midpoint(lo, hi)
        if mid is None:
            break
        (ok,) = yield [mid]
        lo, hi = (mid, hi) if ok else (lo, mid)
    return Bracket(lo, hi, monotone)


def drive(
    searches: Mapping[Any, Search], evaluate: Callable[[list[tuple[Any, float]]], list[bool]]
) -> dict[Any, Bracket]:
    """Run every search in rounds: each round collects the values every live search asks
    for, calls ``evaluate([(key, value), ...])`` once, and sends each search its results."""
    brackets: dict[Any, Bracket] = {}
    asks: dict[Any, list[float]] = {}
    for key, gen in searches.items():
        asks[key] = next(gen)
    while asks:
        batch = [(key, v) for key, values in asks.items() for v in values]
        results = evaluate(batch)
        at = 0
        nxt: dict[Any, list[float]] = {}
        for key, values in asks.items():
            mine, at = results[at : at + len(values)], at + len(values)
            try:
                nxt[key] = searches[key].send(list(mine))
            except StopIteration as stop:
                brackets[key] = stop.value
        asks = nxt
    return brackets


def find_margin(
    axis: MarginAxis,
    scan: Sequence[float],
    passes: Callable[[float], bool],
    steps: int = BISECT_STEPS,
) -> Bracket:
    """The :class:`Bracket` of one search with the pass/fail function ``passes(value)``."""
    return drive({0: margin_search(axis, scan, steps)}, lambda b: [passes(v) for _, v in b])[0]


@dataclass(frozen=True)
class Evaluation:
    """One controller at one axis value: the criterion's metric (mean over the runs; the worse
    of both signs on a two-sided axis; NaN if every run diverged), the runs that diverged, and
    whether it passed."""

    controller: str
    axis: str
    value: float
    metric: float
    diverged: int
    passed: bool


@dataclass(frozen=True)
class Margin:
    """The margin of one controller on one axis (see :class:`Bracket`); ``ideal`` is the
    criterion metric on the ideal plant, ``limit`` the value that passes."""

    controller: str
    axis: str
    margin: float | None
    first_fail: float | None
    monotone: bool
    ideal: float
    limit: float
    evaluations: int

    @property
    def bounded(self) -> bool:
        return self.first_fail is not None

    def row(self) -> dict[str, Any]:
        """A row of margins.csv."""
        ax = AXES[self.axis]
        return {
            "controller": self.controller,
            "axis": self.axis,
            "unit": ax.unit,
            "margin": self.margin,
            "first_fail": self.first_fail,
            "bounded": self.bounded,
            "monotone": self.monotone,
            "direction": "smallest passing" if ax.smallest else "largest passing",
            "ideal_metric": self.ideal,
            "metric_limit": self.limit,
            "evaluations": self.evaluations,
        }


@dataclass(frozen=True, eq=False)
class MarginsResult:
    """The margins of every controller on every axis, and every evaluation behind them.

    Attributes
    ----------
    prepared : Prepared
        The experiment (its controllers, those the design can run).
    gains : CertifiedGains
        The design the LMI laws used.
    criterion : Criterion
        What passes.
    axes : tuple of str
        The axes searched, in ``AXES`` order given.
    runs, seed : int
        Monte Carlo runs of every evaluation, and the root seed of their one noise draw.
    margins : tuple of Margin
        Per controller, then axis.
    evaluations : tuple of Evaluation
        Every evaluation, in the order made (the figures' points).
    scheduler : str
        Where the evaluations ran (``none``, ``local`` or an address).
    elapsed_s : float
        Wall time of the evaluations [s].
    left_out : dict of str to str
        Controllers asked for but not run, and why.
    gains_note : str
        How the gains were obtained.
    """

    prepared: Prepared
    gains: CertifiedGains
    criterion: Criterion
    axes: tuple[str, ...]
    runs: int
    seed: int
    margins: tuple[Margin, ...]
    evaluations: tuple[Evaluation, ...]
    scheduler: str
    elapsed_s: float
    left_out: dict[str, str] = field(default_factory=dict)
    gains_note: str = ""

    @property
    def controllers(self) -> tuple[str, ...]:
        """The controllers scanned, in the order of ``margins``."""
        return tuple(dict.fromkeys(m.controller for m in self.margins))

    def margin(self, controller: str, axis: str) -> Margin:
        """The margin of ``controller`` on ``axis``."""
        for m in self.margins:
            if (m.controller, m.axis) == (controller, axis):
                return m
        msg = f"no margin of {controller!r} on {axis!r} in this result"
        raise KeyError(msg)

    @property
    def title(self) -> str:
        """One line naming the experiment, its runs, seed and criterion (the report's title)."""
        return (
            f"{self.prepared.name}: margins, {self.runs} runs, seed {self.seed}, "
            f"criterion {self.criterion.text}"
        )

    def meta(self) -> dict[str, Any]:
        """What margins.json records besides the rows (and the physical plant, for its
        runs: ``slipbench.report.tables.plant_meta``)."""
        from slipbench.report.tables import plant_meta

        T = self.prepared.spec.sample_time
        return {
            **plant_meta(self.prepared.scenario.physics),
            "config": self.prepared.name,
            "config_sha256": self.prepared.config_sha256,
            "runs": self.runs,
            "seed": self.seed,
            "sample_time": T,
            "criterion": self.criterion.text,
            "criterion_meaning": self.criterion.describe(),
            "axes": {
                a: {
                    "key": AXES[a].key,
                    "unit": AXES[a].unit,
                    "margin_is": AXES[a].meaning,
                    "smallest": AXES[a].smallest,
                    "log_scale": AXES[a].geometric,
                }
                for a in self.axes
            },
            "scheduler": self.scheduler,
            "elapsed_s": self.elapsed_s,
            "left_out": dict(self.left_out),
            "mu": self.gains.mu,
            "note": "simulation estimates on the same noise for every controller; the "
            "certificate covers the ideal plant only",
        }

    def table(self) -> str:
        """margins.md (Markdown)."""
        from slipbench.report.margins import margins_markdown

        return margins_markdown(self)

    def _repr_markdown_(self) -> str:
        return self.table()

    def to_json(self) -> dict[str, Any]:
        """The object of margins.json (and of ``slipbench margins --json``): the provenance
        (:meth:`meta`), the margins and every evaluation; a value that does not exist or is not
        finite is written as null."""
        from slipbench.report.margins import margins_document

        return margins_document(self)

    def write(self, out_dir, *, plots: bool = True, report: str | None = None) -> list:
        """Write margins.csv/.md/.json, (with ``plots``) one PNG per axis and (with ``report``,
        the command line it records) report.html; the paths."""
        from pathlib import Path

        from slipbench.report.margins import write_margins

        written = write_margins(self, Path(out_dir), plots=plots)
        if report is not None:
            written.append(
                self.write_report(out_dir, [p for p in written if p.suffix == ".png"], report)
            )
        return written

    def plot(self, out_dir) -> list:
        """Write one PNG per axis, ``margins_<axis>.png`` (the criterion's metric against the
        axis value, the margins marked), into ``out_dir``; returns their paths."""
        from pathlib import Path

        from slipbench.report.margins import plot_margins

        return plot_margins(self, Path(out_dir))

    def write_report(self, out_dir, figures=(), command: str = ""):
        """Write ``report.html`` (one self-contained file, with ``figures`` inlined and the
        ``command`` that made it) into ``out_dir``; returns its path."""
        from pathlib import Path

        from slipbench.io import write_text
        from slipbench.report.html import margins_report

        page = margins_report(self, list(figures), command)
        return write_text(Path(out_dir) / "report.html", page)


def _evaluate_points(prep: Prepared, gains: CertifiedGains, points, noise, metric: str):
    """``(mean metric, diverged runs)`` of each ``(controller, plant)`` of ``points``, on the
    same ``noise`` (the function a Dask worker runs for one chunk of a round)."""
    from slipbench.closedloop.controllers import make_controller
    from slipbench.closedloop.controllers.base import ControllerContext
    from slipbench.closedloop.metrics import per_run_metrics
    from slipbench.closedloop.simulate import simulate
    from slipbench.experiments.estimate_bound import metric_spec_of

    sc = prep.scenario
    context = ControllerContext.from_gains(gains)
    metric_spec = metric_spec_of(prep, gains)
    made: dict[str, Any] = {}
    out = []
    for name, plant in points:
        if name not in made:
            made[name] = make_controller(name, prep.controllers[name], context)
        tr = simulate(
            replace(sc, plant=plant),
            made[name],
            noise.shape[1],
            0,
            noise=noise,
            metric_spec=metric_spec,
        )
        per_run = per_run_metrics(tr, metric_spec)
        diverged = int(np.count_nonzero(np.asarray(per_run["diverged_fraction"]) > 0))
        values = np.asarray(per_run[metric], dtype=float)
        ok = values[np.isfinite(values)]
        out.append((float(ok.mean()) if ok.size else math.nan, diverged))
    return out


def _chunks(items: list, parts: int) -> list[list]:
    size = max(1, -(-len(items) // max(1, parts)))
    return [items[i : i + size] for i in range(0, len(items), size)]


def run_margins(
    prep: Prepared,
    gains: CertifiedGains | Any = None,
    mc: MonteCarlo | None = None,
    executor: Executor | None = None,
    *,
    axes: Sequence[str] | str | None = None,
    criterion: str | Criterion | None = None,
    on_round: Callable[[int, int], None] | None = None,
) -> MarginsResult:
    """Search every margin of ``prep``'s controllers on ``axes`` (default: every axis of
    :data:`AXES`) with ``criterion`` (default :data:`DEFAULT_CRITERION`); ``mc``'s runs of its
    root seed, one noise draw for everything (default: the config's ``simulation``).

    The axes, the criterion and the memory budget are checked first, then ``gains`` are
    obtained (:func:`~slipbench.experiments.obtain.obtain_gains`, the first step that may solve
    or write) and the controllers the design cannot run are left out.  Each round of the
    searches (the scans first, then one bisection midpoint per unresolved search) is one batch
    of ``(controller, plant)`` simulations, run in this process or, with a Dask ``executor``
    (``"local"`` or an address), split into ``4 x workers`` chunks on one client
    (:func:`~slipbench.experiments.parallel.map_tasks`).  ``on_round(round, simulations)`` is
    called before each round.
    """
    from slipbench.experiments.compare import unavailable
    from slipbench.experiments.memory import check_budget
    from slipbench.experiments.obtain import obtain_gains
    from slipbench.experiments.parallel import dask_client

    names = parse_axes(axes)
    crit = parse_criterion(DEFAULT_CRITERION if criterion is None else criterion)
    mc = MonteCarlo.of(prep.config) if mc is None else mc
    executor = Executor() if executor is None else executor
    check_budget(mc.runs, prep.scenario.steps, 1, 1, "margins")
    certified, note = obtain_gains(prep, gains)  # the first step that may solve or write
    left_out = unavailable(prep.controllers, certified)
    if left_out:
        kept = {k: v for k, v in prep.controllers.items() if k not in left_out}
        if not kept:
            name, why = next(iter(left_out.items()))
            msg = f"{name} cannot run: {why}; choose other --controllers"
            raise UsageError(msg)
        prep = replace(prep, controllers=kept)
    search = (certified, names, crit, mc, executor, on_round, note, left_out)
    if executor.in_process:
        return _run_margins(prep, *search, None)
    # one client (and, for "local", one cluster) for every round of the search
    with dask_client(executor.scheduler, executor.workers) as client:
        return _run_margins(prep, *search, client)


def _run_margins(
    prep, gains, axes, criterion, mc, executor, on_round, gains_note, left_out, client
) -> MarginsResult:
    """:func:`run_margins` with its Dask ``client`` (None in process)."""
    from slipbench.closedloop.simulate import run_noise
    from slipbench.experiments.parallel import map_tasks, worker_count

    runs, seed, scheduler, workers = mc.runs, mc.seed, executor.scheduler, executor.workers

    sc = prep.scenario
    T, vmax, steps = prep.spec.sample_time, prep.spec.max_wheel_speed, sc.steps
    substeps = substeps_of(prep.config)  # the traction plant's default when absent
    noise = run_noise(seed, runs, steps)  # the one draw every controller and plant sees
    names = list(prep.controllers)
    metric = criterion.metric
    t0 = time.perf_counter()
    rounds = 0

    def simulate_batch(points: list[tuple[str, PlantModel]]) -> list[tuple[float, int]]:
        nonlocal rounds
        rounds += 1
        if on_round is not None:
            on_round(rounds, len(points))
        if client is None:
            return _evaluate_points(prep, gains, points, noise, metric)
        parts = _chunks(points, 4 * worker_count(workers))
        results: dict[int, list] = {}
        args = [(prep, gains, part, noise, metric) for part in parts]
        map_tasks(_evaluate_points, args, scheduler, workers, results.__setitem__, client=client)
        return [r for i in range(len(parts)) for r in results[i]]

    ideal_plant = PlantModel.of(substeps=substeps)
    ideal = {
        name: value
        for name, (value, _) in zip(
            names, simulate_batch([(n, ideal_plant) for n in names]), strict=True
        )
    }
    evaluations: list[Evaluation] = []

    def evaluate(batch: list[tuple[tuple[str, str], float]]) -> list[bool]:
        points, owners = [], []
        for i, ((name, axis), value) in enumerate(batch):
            for plant in AXES[axis].plants(value, substeps):
                points.append((name, plant))
                owners.append(i)
        results = simulate_batch(points)
        verdicts = []
        for i, ((name, axis), value) in enumerate(batch):
            mine = [r for r, o in zip(results, owners, strict=True) if o == i]
            worst = max((v for v, _ in mine), key=lambda v: math.inf if math.isnan(v) else v)
            diverged = sum(d for _, d in mine)
            ok = diverged == 0 and math.isfinite(worst) and worst <= criterion.limit(ideal[name])
            evaluations.append(Evaluation(name, axis, float(value), worst, diverged, ok))
            verdicts.append(ok)
        return verdicts

    searches = {
        (name, axis): margin_search(AXES[axis], AXES[axis].scan(T, vmax, steps))
        for name in names
        for axis in axes
    }
    brackets = drive(searches, evaluate)
    counts: dict[tuple[str, str], int] = {}
    for e in evaluations:
        counts[e.controller, e.axis] = counts.get((e.controller, e.axis), 0) + 1
    margins = tuple(
        Margin(
            name,
            axis,
            brackets[name, axis].margin,
            brackets[name, axis].first_fail,
            brackets[name, axis].monotone,
            ideal[name],
            criterion.limit(ideal[name]),
            counts[name, axis],
        )
        for name in names
        for axis in axes
    )
    return MarginsResult(
        prep,
        gains,
        criterion,
        tuple(axes),
        runs,
        seed,
        margins,
        tuple(evaluations),
        scheduler,
        time.perf_counter() - t0,
        dict(left_out or {}),
        gains_note,
    )
