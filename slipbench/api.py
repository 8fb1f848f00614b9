"""The public Python API of slipbench, a façade: every CLI command is one of these calls.

``__all__`` is the API (its functions, result and request types are also ``slipbench.<name>``);
all else, here and in the subpackages, may change without notice.  Each call checks its
arguments once, as typed run requests (:class:`MonteCarlo`, :class:`Record`, :class:`Executor`,
:class:`LogInput`, :class:`BagOutput`: give them, or the keywords they are made from), and hands
them unchanged to the module that does the work.  Paths in the examples are relative to the
repository root; gains default to ``artifacts/<name>.h5`` in the working directory, as on the
command line.  A ``config`` is a Config, a YAML path, or a :func:`prepare`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

from slipbench.config import Config
from slipbench.config import load_config as _load_config
from slipbench.design.gains import CertifiedGains
from slipbench.design.robust import SlipAnalysis
from slipbench.design.tolerance import SCOPE as _SLIP_ERROR_SCOPE
from slipbench.experiments.compare import KEEP_TRACES as _KEEP_TRACES
from slipbench.experiments.compare import CompareResult
from slipbench.experiments.export import ExportResult, export_law
from slipbench.experiments.margins import AXES as _MARGIN_AXES
from slipbench.experiments.margins import DEFAULT_CRITERION as MARGIN_CRITERION
from slipbench.experiments.margins import MarginsResult
from slipbench.experiments.obtain import ensure_gains, load_gains, synthesize
from slipbench.experiments.prepare import Prepared, prepare
from slipbench.experiments.requests import BagOutput, Executor, LogInput, MonteCarlo, Record, pick
from slipbench.experiments.score import ScoreResult
from slipbench.experiments.sweep import SweepResult, parse_grid
from slipbench.export.formats import FORMATS
from slipbench.export.lawdata import load_law
from slipbench.report.figures import figure_pool
from slipbench.report.html import write_report
from slipbench.studies.physics import DEFAULT_TERRAINS as PHYSICS_DEFAULT_TERRAINS
from slipbench.studies.physics import PLANTS as PHYSICS_PLANTS
from slipbench.studies.physics import TERRAIN_LABELS as PHYSICS_TERRAINS
from slipbench.studies.physics import PhysicsStudy, physics
from slipbench.studies.robustness import robustness
from slipbench.studies.tuning import judged
from slipbench.upkeep.bench import bench
from slipbench.upkeep.regression import DEFAULT_RUNS, DEFAULT_STORE, TOLERANCES, regress

# fmt: off
__all__ = [
    "EXPORT_FORMATS", "KEEP_TRACES", "MARGIN_AXES", "MARGIN_CRITERION",
    "PHYSICS_DEFAULT_TERRAINS", "PHYSICS_PLANTS", "PHYSICS_TERRAINS", "REGRESSION_RUNS",
    "REGRESSION_STORE", "REGRESSION_TOLERANCES", "SLIP_ERROR_SCOPE",
    "BagOutput", "Executor", "ExportResult", "LogInput", "MarginsResult", "MonteCarlo",
    "PhysicsStudy", "Record", "ScoreResult", "SlipAnalysis", "SweepResult",
    "advise", "bench", "check_seed", "compare", "controller_names", "engine_notes",
    "ensure_gains", "export_law", "figure_pool", "init_config", "load_config", "load_gains",
    "load_law", "margins", "parse_grid", "physics", "prepare", "presets", "regress", "robustness",
    "score", "simulate", "sweep", "synthesize", "write_report",
]
# fmt: on

GainsLike = CertifiedGains | Path | str | None
ConfigLike = Config | Prepared | Path | str
# One ``#:`` comment per constant: the API reference shows it as the constant's description.
#: The formats :func:`export_law` writes.
EXPORT_FORMATS = FORMATS
#: Where :func:`regress` finds the stored cases (relative to the repository root).
REGRESSION_STORE = DEFAULT_STORE
#: The runs :func:`regress` gives a case stored for the first time.
REGRESSION_RUNS = DEFAULT_RUNS
#: The tolerances :func:`regress` compares each quantity with against the stored one.
REGRESSION_TOLERANCES = TOLERANCES
#: What ``gains.slip_error_tolerated`` and ``gains.analyse(slip_error=)`` (a
#: :class:`SlipAnalysis`) are a guarantee for, in words.
SLIP_ERROR_SCOPE = _SLIP_ERROR_SCOPE
#: The runs of each controller :func:`compare` keeps traces of by default beyond 1000 runs,
#: and that ``CompareResult.write_bag`` writes.
KEEP_TRACES = _KEEP_TRACES
#: :func:`margins`'s axes: name -> the config key it scans.
MARGIN_AXES = {name: axis.key for name, axis in _MARGIN_AXES.items()}


def check_seed(seed: Any, name: str = "seed") -> int:
    """``seed`` as an int when it is a root seed (an integer in [0, 2^64): the 64-bit key of
    the counter-based generator), else ``UsageError`` "NAME: expected an integer in [0, 2^64);
    found SEED".  The one seed check: every command's ``--seed``, every ``seed`` argument here
    (:class:`MonteCarlo`), and ``simulation.seed`` (``ConfigError`` with the same words)."""
    from slipbench.closedloop.engine.noise import check_seed as _check_seed

    return _check_seed(seed, name)


def load_config(path: Path | str, overrides: Mapping[str, Any] | None = None) -> Config:
    """Read and validate a YAML config; ``overrides`` maps dotted keys to values, applied
    before validation with the meaning of ``--set``: an integer component indexes a list
    (``{"design.slip.1": 0.25}``); a list of ``"key=value"`` strings (YAML values) works too.
    Errors: a one-line ``ConfigError`` naming the key, what was expected and what was found.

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


def compare(
    config: ConfigLike,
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
    log_topics: Mapping[str, str | None] | None = None,
    keep: int | None = None,
    bands: bool | None = None,
    mc: MonteCarlo | None = None,
    record: Record | None = None,
    executor: Executor | None = None,
    log: LogInput | None = None,
) -> CompareResult:
    """Run the controllers on the same noisy Monte Carlo runs and summarise the metrics.

    ``gains``: certified gains or an artefact path; by default ``artifacts/<name>.h5`` is
    reused, or synthesised and written.  ``controllers`` default to the config's; ``on_step(
    controller, k)`` is called after each simulated step.  The requests, each given whole or by
    its keywords (not both):

    * ``mc`` = :class:`MonteCarlo` (``runs`` >= 1, ``seed``; default the config's
      ``simulation``);
    * ``record`` = :class:`Record` (``keep`` >= 1: ``.traces`` holds the first ``keep`` runs,
      default every run up to 1000 runs, else the first 20; ``bands=False``: no figures' bands,
      less work and memory; neither changes a metric);
    * ``executor`` = :class:`Executor` (``scheduler`` None or ``"none"``: in this process;
      ``"local"``: a new Dask LocalCluster of ``workers`` processes; else a scheduler address;
      on a cluster the runs go in chunks of ``chunk`` runs, merged in run order: the same
      metrics as in this process);
    * ``log`` = :class:`LogInput` (``include_log``: a recorded run, ``trace.csv`` layout or a
      ROS 2 bag with its ``log_topics``, see :func:`score`, added as a column labelled
      ``log_label``, default the file's stem).

    Every argument is checked before anything is solved or written.  Returns a
    :class:`~slipbench.CompareResult`: ``.metrics`` (rows as metrics.csv), ``.per_run``,
    ``.traces[name]``, ``.to_json()``, ``.write(out_dir)``, ``.write_bag(path)`` (the runs as a
    ROS 2 bag), ``.plot(out_dir)``; simulation estimates, not certified bounds.

    Examples
    --------
    >>> import slipbench
    >>> cfg = slipbench.load_config("configs/paper.yaml")
    >>> res = slipbench.compare(cfg, runs=2, controllers=["canudas", "adaptive"])
    >>> sorted(res.traces), res.metrics[0][:2]
    (['adaptive', 'canudas'], ('canudas', 'rms_e_x'))
    >>> print(res.table().splitlines()[4])
    | metric [unit] | canudas | adaptive |
    >>> again = slipbench.compare(cfg, controllers="canudas", mc=slipbench.MonteCarlo(2, seed=0))
    >>> again.metrics[0].mean == res.metrics[0].mean
    True
    """
    from slipbench.experiments.compare import run_compare

    prep = prepare(config, controllers)
    mc = pick(mc, partial(MonteCarlo.of, prep.config), runs=runs, seed=seed)
    record = pick(record, _record, traces=keep, bands=bands)
    executor = pick(executor, Executor.of, scheduler=scheduler, workers=workers, chunk=chunk)
    log = pick(log, LogInput.of, path=include_log, label=log_label, topics=log_topics)
    return run_compare(prep, gains, mc, record, executor, log=log, on_step=on_step)


def _record(traces: int | None, bands: bool | None) -> Record:
    return Record(traces, True if bands is None else bands)


def margins(
    config: ConfigLike,
    gains: GainsLike = None,
    *,
    controllers: Sequence[str] | str | None = None,
    runs: int | None = None,
    seed: int | None = None,
    axes: Sequence[str] | str | None = None,
    criterion: str | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    on_round: Callable[[int, int], None] | None = None,
    mc: MonteCarlo | None = None,
    executor: Executor | None = None,
) -> MarginsResult:
    """How much input delay, motor lag, acceleration limit and model error each controller
    survives: per controller and axis (:data:`~slipbench.api.MARGIN_AXES`, the others ideal)
    the most severe value at which no run diverges and ``criterion`` holds (default
    :data:`~slipbench.api.MARGIN_CRITERION`, ``"rms_e_y<=2x"``: at most twice the ideal plant's
    mean; ``METRIC<=V`` is absolute), by a coarse scan then bisection, on the same noise for
    every controller and plant.  ``accel``'s margin is the *smallest* passing limit;
    ``wheel_base`` and ``wheel_radius`` pass when both signs do (see
    ``slipbench.experiments.margins``).  ``controllers`` default to the config's, without slow
    ones; ``mc`` (or ``runs``/``seed``) and ``executor`` (or ``scheduler``/``workers``) as in
    :func:`compare`.  Every argument is checked before anything is solved.
    ``on_round(round, simulations)`` before each batch.

    Returns a :class:`MarginsResult`: ``.margins`` (``.margin``, ``.first_fail``,
    ``.bounded``, ...), ``.evaluations``, ``.table()``, ``.to_json()``, ``.write(out_dir)``;
    simulation estimates of the plant the certificate does not cover.

    Examples
    --------
    >>> import slipbench
    >>> res = slipbench.margins("configs/paper.yaml", runs=2, controllers=["canudas", "adaptive"],
    ...                         axes=["delay"])
    >>> [(m.controller, m.axis) for m in res.margins]
    [('canudas', 'delay'), ('adaptive', 'delay')]
    """
    from slipbench.experiments.margins import run_margins

    prep = prepare(config, controllers, fast=True)
    mc = pick(mc, partial(MonteCarlo.of, prep.config), runs=runs, seed=seed)
    executor = pick(
        executor, partial(Executor.of, command="margins"), scheduler=scheduler, workers=workers
    )
    return run_margins(prep, gains, mc, executor, axes=axes, criterion=criterion, on_round=on_round)


def score(
    log: Path | str | LogInput,
    config: ConfigLike,
    gains: GainsLike = None,
    *,
    label: str | None = None,
    topics: Mapping[str, str | None] | None = None,
) -> ScoreResult:
    """Score a recorded run with the metrics of :func:`compare`.

    ``log`` is a CSV in the ``trace.csv`` layout: at least ``t,x,y,theta,x_ref,y_ref, theta_ref``
    (the wheel columns ``v_r,v_l``, inputs ``u1,u2`` and commands ``v_r_cmd, v_l_cmd`` are
    optional); or a ROS 2 bag (a rosbag2 directory, ``.mcap`` or ``.db3``) whose ``topics`` map the
    roles ``pose`` (default ``/odom``), ``reference`` (default: the config's trajectory over the
    log's times), ``cmd`` (default ``/cmd_vel`` if present), ``slip``, ``slip_estimate``,
    ``lateral_skid`` (the physics metrics) and the raw sensor topics ``joint_state``, ``imu``,
    ``speed`` (the config's estimator runs on them) to topics (``slipbench.bags.read``); or a
    :class:`LogInput` of them.  ``config`` gives the state box, v^M, the divergence limit and the
    design whose ellipsoid ``ellipsoid_fraction`` uses.  Returns a :class:`ScoreResult`: ``.values``
    (None: not available), ``.missing``, ``.table()``, ``.to_json()``, ``.mu``, ``.note``,
    ``.warnings`` (what reading a bag assumed, the log's time step against ``sample_time``, and
    jumps in its time).

    Examples
    --------
    >>> import slipbench
    >>> tr = slipbench.simulate("configs/paper.yaml", controller="adaptive")
    >>> path = tr.write_csv("out/doc-trace.csv")
    >>> m = slipbench.score(path, "configs/paper.yaml")
    >>> round(m.values["rms_e_y"], 4), m.values["slip_clip_fraction"], m.missing[0]
    (0.0226, None, 'slip_clip_fraction')
    """
    from slipbench.experiments.score import run_score

    given = log if isinstance(log, LogInput) else None
    log = pick(given, partial(LogInput, log), label=label, topics=topics)
    return run_score(prepare(config, closed_loop=False), gains, log)


def simulate(
    config: ConfigLike,
    gains: GainsLike = None,
    *,
    controller: str = "adaptive",
    runs: int = 1,
    seed: int | None = None,
):
    """Simulate ``runs`` closed loops of one controller; the same runs as :func:`compare`'s.

    Returns time-major ``Traces`` (axis 0 time, axis 1 run); ``.write_csv(path)``: run 0.

    Examples
    --------
    >>> import slipbench
    >>> tr = slipbench.simulate("configs/paper.yaml", controller="canudas")
    >>> tr.e_true.shape  # 600 samples of 0.1 s, one run, (e_x, e_y, e_theta)
    (601, 1, 3)
    """
    return compare(config, gains, runs=runs, seed=seed, controllers=[controller]).traces[controller]


def sweep(
    config: Config | Path | str,
    grid: Mapping[str, Any] | Sequence,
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
    metric: str = "mu",
    mc: MonteCarlo | None = None,
    executor: Executor | None = None,
) -> SweepResult:
    """Synthesise and certify (and with ``compare`` simulate) every point of a grid.

    ``config`` is the base experiment (a path is read once; ``overrides``, as ``--set``, apply
    first); ``grid`` as :func:`parse_grid`, the cartesian product.  With ``compare`` the Monte
    Carlo compare runs on every certified point (``mc``, or ``runs`` >= 1 and ``seed``;
    ``controllers``, default the config's without slow ones).  ``executor``, or ``scheduler``
    None: a local Dask cluster (one worker per core, or ``workers``); ``"none"``: serially in
    this process; else a Dask scheduler address.  ``cache`` holds per-point results; ``force``
    recomputes them.  ``on_result(index, point, source)`` is called as each point completes.
    ``metric`` (what the figure of ``.write`` will show) is checked before any work.

    Returns a :class:`SweepResult`: ``.results`` (one typed point each), ``.to_csv()``,
    ``.write(out_dir)``, and the tuning study's ``.verdicts`` (``slipbench.studies.tuning``:
    does a certified design beat the slip-compensated baselines; empty unless ``compare`` ran
    them).

    Examples
    --------
    >>> import slipbench
    >>> res = slipbench.sweep("configs/paper.yaml", {"design.slip.1": [0.3, 0.4]},
    ...                       scheduler="none", cache="artifacts/doc-sweeps")
    >>> [r.status.value for r in res.results]
    ['certified', 'refused']
    """
    from slipbench.experiments import sweep as sw

    raw, base = sw.base_config(config, overrides)
    axes = parse_grid(grid)
    executor = pick(
        executor, partial(Executor.of, command="sweep"), scheduler=scheduler, workers=workers
    )
    mc = pick(mc, partial(MonteCarlo.of, base), runs=runs, seed=seed)
    request = sw.CompareRequest.of(base, mc, controllers) if compare else None
    options = {"cache": cache, "force": force, "on_result": on_result, "metric": metric}
    return judged(sw.sweep_grid(raw, base, axes, request, executor, **options))


def advise(config: ConfigLike):
    """Config changes that make a failing design certify (one key, else a whole vector, else two
    keys), best first, each checked by synth's own solve of its exact ``--set`` text (~12 s):
    ``Suggestion`` with ``.sets`` (``--set`` items), ``.set`` (joined), ``.why``, ``.mu``."""
    from slipbench.experiments.prepare import config_of
    from slipbench.studies.advice import advise as _advise

    return _advise(config_of(config))  # not prepare(): a refused design has no spec to build


def engine_notes(listener: Callable[[str], None] | None):
    """The context of one command: the engine policy's one-line notes go to ``listener`` (a
    simulation ran the numpy loop because the kernel is not compiled yet, or it is being
    compiled), and a compile a small job asked for starts in a background process when the
    block ends (``slipbench.closedloop.engine.policy.commands``, ``SLIPBENCH_KERNEL``)."""
    from slipbench.closedloop.engine.policy import commands

    return commands(listener)


def controller_names() -> tuple[str, ...]:
    """The registered controllers, in table order (``compare --controllers``)."""
    from slipbench.closedloop.controllers import registry

    return registry.names()


def presets() -> dict[str, str]:
    """The robot presets of ``slipbench init``: name -> title."""
    from slipbench.config.presets import PRESETS

    return {name: p.title for name, p in PRESETS.items()}


def init_config(
    robot: str | None = None,
    *,
    from_trajectory: bool = False,
    wheel_base: float | None = None,
    max_wheel_speed: float | None = None,
    sample_time: float | None = None,
    max_slip: float | None = None,
    name: str | None = None,
    log: Callable[[str], None] | None = None,
):
    """The commented YAML config ``slipbench init`` writes, as an ``InitResult`` (``.text``,
    also ``str(result)``; ``.certified``, ``.mu``, ``.rung``, ``.attempt``, ``.reason``).

    A robot preset (:func:`presets`, default ``"paper"``; ``from_trajectory`` derives
    ``design.wheel_speed_ref`` from the trajectory), or a robot's own numbers: ``wheel_base``
    [m], ``max_wheel_speed`` [m/s] and ``sample_time`` [s] (all three), ``max_slip`` [-]
    (default 0.2) and ``name``; that design is derived (docs/guide/robot.md), solved and
    certified by :func:`synthesize` before the text is returned, and its header says the
    outcome (``.certified`` False: it did not certify, ``.reason`` says why); ``log(line)`` is
    told before that solve, once every argument is checked.  Bad numbers, or a preset with
    numbers: ``UsageError``.

    Examples
    --------
    >>> import slipbench
    >>> mine = slipbench.init_config(wheel_base=0.43, max_wheel_speed=2.0, sample_time=0.02,
    ...                              max_slip=0.3, name="datasheet_robot")
    >>> mine.certified, "# Certified when written: mu =" in mine.text
    (True, True)
    """
    from slipbench.config.presets import init_result

    numbers = {"wheel_base": wheel_base, "max_wheel_speed": max_wheel_speed}
    numbers |= {"sample_time": sample_time, "max_slip": max_slip, "name": name}
    return init_result(synthesize, robot, from_trajectory=from_trajectory, log=log, **numbers)
