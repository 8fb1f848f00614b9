"""The public Python API of slipbench: every CLI command is one of these calls.

``__all__`` is the API (its functions and result types are also ``slipbench.<name>``); all
else, here and in the subpackages, may change without notice.  Paths in the examples are
relative to the repository root; gains default to ``artifacts/<name>.h5`` in the working
directory, as on the command line.  A ``config`` is a Config, a YAML path, or a :func:`prepare`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from slipbench.config import Config
from slipbench.config import load_config as _load_config
from slipbench.design.gains import CertifiedGains
from slipbench.design.robust import SlipAnalysis
from slipbench.design.tolerance import SCOPE as _SLIP_ERROR_SCOPE
from slipbench.errors import UsageError
from slipbench.experiments.compare import KEEP_TRACES as _KEEP_TRACES
from slipbench.experiments.compare import CompareResult
from slipbench.experiments.margins import AXES as _MARGIN_AXES
from slipbench.experiments.margins import DEFAULT_CRITERION as _MARGIN_CRITERION
from slipbench.experiments.margins import MarginsResult
from slipbench.experiments.prepare import Prepared
from slipbench.experiments.regression import DEFAULT_RUNS, DEFAULT_STORE, TOLERANCES
from slipbench.experiments.results import ExportResult, SweepResult
from slipbench.experiments.score import ScoreResult
from slipbench.export.formats import FORMATS
from slipbench.export.lawdata import load_law

# fmt: off
__all__ = [
    "EXPORT_FORMATS", "KEEP_TRACES", "MARGIN_AXES", "MARGIN_CRITERION", "REGRESSION_RUNS",
    "REGRESSION_STORE",
    "REGRESSION_TOLERANCES", "SLIP_ERROR_SCOPE", "ExportResult", "MarginsResult", "ScoreResult",
    "SlipAnalysis", "SweepResult",
    "advise", "bag_target", "bench", "check_seed", "compare", "controller_names",
    "describe_scheduler",
    "ensure_gains", "export_law", "figure_pool", "init_config", "load_config", "load_gains",
    "load_law",
    "margins", "margins_json", "metrics_json", "on_engine_note", "parse_grid", "prepare",
    "presets", "regress",
    "robustness",
    "scheduler_warnings", "score", "simulate", "sweep",
    "synthesize", "write_report",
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
#: :func:`margins`'s default criterion (besides "no run diverges").
MARGIN_CRITERION = _MARGIN_CRITERION


def check_seed(seed: Any, name: str = "seed") -> int:
    """``seed`` as an int when it is a root seed (an integer in [0, 2^64): the 64-bit key of
    the counter-based generator), else ``UsageError`` "NAME: expected an integer in [0, 2^64);
    found SEED".  The one seed check: every command's ``--seed``, every ``seed`` argument here,
    and ``simulation.seed`` (``ConfigError`` with the same words) go through it."""
    from slipbench.closedloop.counter_rng import check_seed as _check_seed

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


def prepare(
    config: ConfigLike,
    controllers: Sequence[str] | str | None = None,
    *,
    closed_loop: bool = True,
    source: str | None = None,
) -> Prepared:
    """Validate an experiment once, for several calls: config, design spec, hash, the sampled
    scenario (unless ``closed_loop`` is False) and the controllers (default: the config's).
    Every check that needs no file and no solve happens here (``UsageError``, ``ConfigError``);
    ``source`` names the config in messages (default: its path).

    Examples
    --------
    >>> import slipbench
    >>> prep = slipbench.prepare("configs/paper.yaml", ["canudas", "adaptive"])
    >>> prep.scenario.steps, list(prep.controllers)
    (600, ['canudas', 'adaptive'])
    """
    from slipbench.experiments.prepare import prepare as _prepare

    if isinstance(config, Prepared):
        if controllers is not None:
            msg = "controllers are chosen when the experiment is prepared, not again"
            raise UsageError(msg)
        return config
    if isinstance(config, str | Path):
        source = str(config) if source is None else source
        config = _load_config(config)
    return _prepare(config, controllers, closed_loop=closed_loop, source=source or "")


def synthesize(config: ConfigLike) -> CertifiedGains:
    """Solve the LMI problem (40) for ``config`` and certify the answer (nothing is written).

    Returns :class:`CertifiedGains`: ``.mu``, ``.P``, ``.S``, ``.gains`` (16, 2, 3),
    ``.vertices`` (16, 4), ``.certificate``, ``.config_sha256``, ``.save(path)``, ``.law()``,
    and what it guarantees under slip-estimation error (:data:`~slipbench.api.SLIP_ERROR_SCOPE`):
    ``.slip_error_tolerated`` and ``.analyse(slip_error=delta)`` (a :class:`SlipAnalysis`).
    Raises ``DesignRefused`` (meaningless design, nothing solved), ``DesignInfeasible``
    (``.groups`` names the constraint groups), ``SolverFailed`` or ``DesignUncertified``.

    Examples
    --------
    >>> import slipbench
    >>> gains = slipbench.synthesize(slipbench.load_config("configs/paper.yaml"))
    >>> round(gains.mu, 3), gains.gains.shape, gains.certificate.passed
    (147.674, (16, 2, 3), True)
    >>> law = gains.law()
    >>> law([[0.0, 0.0, 0.0]], [[1.0, 1.0]], [[0.2, 0.2]])  # no error: v_ref / (1 - i)
    array([[1.25, 1.25]])
    >>> round(gains.slip_error_tolerated, 4)  # E(P) invariant for |i - i_hat| <= this
    0.012
    >>> a = gains.analyse(slip_error=0.01)
    >>> a.invariant, round(a.ultimate_level, 3)
    (True, 0.946)
    """
    from slipbench.experiments.gains import solve

    return solve(prepare(config, closed_loop=False))


def ensure_gains(config: ConfigLike, out: Path | str | None = None, *, force: bool = False):
    """Reuse the artefact ``out`` (default ``artifacts/<name>.h5``) if it is valid for
    ``config``, else synthesise, certify and write it (what ``slipbench synth`` does).
    Returns a ``GainsOutcome``: ``.gains``, ``.action`` (``"up-to-date"`` or ``"solved"``) and
    ``.reason`` (why a solve happened).  Raises as :func:`synthesize`; nothing is written then.

    Examples
    --------
    >>> import slipbench
    >>> slipbench.ensure_gains("configs/paper.yaml").gains.path.as_posix()  # reused or written
    'artifacts/paper.h5'
    >>> slipbench.ensure_gains("configs/paper.yaml").action  # now it is there
    'up-to-date'
    """
    from slipbench.experiments.gains import ensure_gains as _ensure

    prep = prepare(config, closed_loop=False)
    return _ensure(prep, None if out is None else Path(out), force=force)


def load_gains(path: Path | str, config: ConfigLike | None = None) -> CertifiedGains:
    """Read a gain artefact (``.h5``) and re-check it: ``config``, if given, is the config it
    must belong to (same ``config_sha256``); by default the config stored in the artefact, whose
    hash must match.  ``ArtifactError`` when it is missing, unreadable, edited, stale, or fails
    the certificate on load.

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
    return load_for(Path(path), prepare(config, closed_loop=False))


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
    bands: bool = True,
) -> CompareResult:
    """Run the controllers on the same noisy Monte Carlo runs and summarise the metrics.

    ``gains``: certified gains or an artefact path; by default ``artifacts/<name>.h5`` is
    reused, or synthesised and written.  ``runs`` (>= 1) and ``seed`` default to the config's
    ``simulation``; ``controllers`` to its ``controllers`` section.  ``on_step(controller, k)``
    is called after each simulated step.  ``scheduler`` None or ``"none"``: in this process;
    ``"local"``: a new Dask LocalCluster (``workers`` processes, default one per core); else a
    Dask scheduler address.  On a cluster the runs go in chunks of ``chunk`` runs, merged in
    run order: the same metrics as in this process.  ``include_log``: a recorded run
    (``trace.csv`` layout or a ROS 2 bag with its ``log_topics``, see :func:`score`) added
    as a column labelled ``log_label`` (default: the file's stem).  ``keep`` (>= 1):
    ``.traces`` holds the first ``keep`` runs (default: every run up to 1000 runs, else the
    first 20); ``bands=False``: no figures' bands (``.bands`` empty, nothing to plot), less
    work and memory.  Neither changes a metric.  Every argument is checked before anything is
    solved or written.

    Returns a :class:`~slipbench.CompareResult`: ``.metrics`` (rows as metrics.csv), ``.per_run``,
    ``.traces[name]``, ``.write(out_dir)``, ``.write_bag(path)`` (the runs as a ROS 2 bag);
    simulation estimates, not certified bounds.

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
    from slipbench.experiments import tasks

    executor = {"scheduler": scheduler, "workers": workers, "chunk": chunk}
    log = {"include_log": include_log, "log_label": log_label, "log_topics": log_topics}
    prep = prepare(config, controllers)
    return tasks.compare(
        prep, gains, runs, seed, on_step=on_step, keep=keep, bands=bands, **executor, **log
    )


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
) -> MarginsResult:
    """How much input delay, motor lag, acceleration limit and model error each controller
    survives: per controller and axis (:data:`~slipbench.api.MARGIN_AXES`, the others ideal)
    the most severe value at which no run diverges and ``criterion`` holds (default
    :data:`~slipbench.api.MARGIN_CRITERION`,
    ``"rms_e_y<=2x"``: at most twice the ideal plant's mean; ``METRIC<=V`` is absolute), by a
    coarse scan then bisection, on the same noise for every controller and plant.  ``accel``'s
    margin is the *smallest* passing limit; ``wheel_base`` and ``wheel_radius`` pass when both
    signs do (see ``slipbench.experiments.margins``).  ``controllers`` default to the
    config's, without slow ones; ``runs``/``seed`` to its ``simulation``; ``scheduler`` as
    :func:`compare`'s (default in this process).  Every argument is checked before anything is
    solved.  ``on_round(round, simulations)`` before each batch.

    Returns a :class:`MarginsResult`: ``.margins`` (``.margin``, ``.first_fail``,
    ``.bounded``, ...), ``.evaluations``, ``.table()``, ``.write(out_dir)``; simulation
    estimates of the plant the certificate does not cover.

    Examples
    --------
    >>> import slipbench
    >>> res = slipbench.margins("configs/paper.yaml", runs=2, controllers=["canudas", "adaptive"],
    ...                         axes=["delay"])
    >>> [(m.controller, m.axis) for m in res.margins]
    [('canudas', 'delay'), ('adaptive', 'delay')]
    """
    from slipbench.experiments import tasks

    if controllers is None and not isinstance(config, Prepared):  # the config's fast ones
        from slipbench.experiments.prepare import fast_controllers

        source = str(config) if isinstance(config, str | Path) else None
        cfg = _load_config(config) if isinstance(config, str | Path) else config
        prep = prepare(cfg, list(fast_controllers(cfg.controllers.enabled())), source=source)
    else:
        prep = prepare(config, controllers)
    executor = {"scheduler": scheduler, "workers": workers, "on_round": on_round}
    return tasks.margins(prep, gains, runs, seed, axes, criterion, **executor)


def score(
    log: Path | str,
    config: ConfigLike,
    gains: GainsLike = None,
    *,
    label: str | None = None,
    topics: Mapping[str, str | None] | None = None,
) -> ScoreResult:
    """Score a recorded run with the metrics of :func:`compare`.

    ``log`` is a CSV in the ``trace.csv`` layout: at least ``t,x,y,theta,x_ref,y_ref,
    theta_ref`` (the wheel columns ``v_r,v_l``, inputs ``u1,u2`` and commands ``v_r_cmd,
    v_l_cmd`` are optional); or a ROS 2 bag (a rosbag2 directory, ``.mcap`` or ``.db3``)
    whose ``topics`` map the roles ``pose`` (default ``/odom``), ``reference`` (default: the
    config's trajectory over the log's times), ``cmd`` (default ``/cmd_vel`` if present),
    ``slip`` and ``slip_estimate`` to topics (``slipbench.bags.read``).
    ``config`` gives the state box, v^M, the divergence limit and the design whose ellipsoid
    ``ellipsoid_fraction`` uses.  Returns a :class:`ScoreResult`: ``.values`` (None: not
    available), ``.missing``, ``.table()``, ``.mu``, ``.note``, ``.warnings`` (what reading a
    bag assumed, the log's time step against ``sample_time``, and jumps in its time).

    Examples
    --------
    >>> import slipbench
    >>> tr = slipbench.simulate("configs/paper.yaml", controller="adaptive")
    >>> path = tr.write_csv("out/doc-trace.csv")
    >>> m = slipbench.score(path, "configs/paper.yaml")
    >>> round(m.values["rms_e_y"], 4), m.values["slip_clip_fraction"], m.missing[0]
    (0.0226, None, 'slip_clip_fraction')
    """
    from slipbench.experiments import tasks

    prep = prepare(config, closed_loop=False)
    table = tasks.read_log(log, prep.config, topics)  # a bad log fails before any solve
    return tasks.score(table, prep, gains, log, label)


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


def parse_grid(grid: Mapping[str, Any] | Sequence = (), grid_file: Path | str | None = None):
    """The axes of a sweep grid: ``{dotted.key: [values] | "start:stop:step"}``, or ``--grid``
    strings ``"key=start:stop:step"`` / ``"key=v1,v2"`` (or parsed axes), then the axes of a
    ``--grid-file`` (``{grid: {key: spec}}``).  Raises ``UsageError`` for an empty grid.

    Examples
    --------
    >>> import slipbench
    >>> [(a.key, a.values) for a in slipbench.parse_grid(["design.slip.1=0.2:0.3:0.05"])]
    [('design.slip.1', (0.2, 0.25, 0.3))]
    """
    from slipbench.experiments.tasks import grid_axes

    return grid_axes(grid, grid_file)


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
) -> SweepResult:
    """Synthesise and certify (and with ``compare`` simulate) every point of a grid.

    ``config`` is the base experiment (a path is read once; ``overrides``, as ``--set``, apply
    first); ``grid`` as :func:`parse_grid`, the cartesian product.  With ``compare`` the Monte
    Carlo compare runs on every certified point (``runs`` >= 1, ``seed``, ``controllers``;
    default controllers: the config's, without slow ones).  ``scheduler`` None: a local Dask
    cluster (one worker per core, or ``workers``); ``"none"``: serially in this process; else a
    Dask scheduler address.  ``cache`` holds per-point results; ``force`` recomputes them.
    ``on_result(index, point, source)`` is called as each point completes.  ``metric`` (what
    the figure of ``.write`` will show) is checked before any work.

    Returns a :class:`SweepResult`: ``.results`` (one typed point each), ``.to_csv()``,
    ``.write(out_dir)``.

    Examples
    --------
    >>> import slipbench
    >>> res = slipbench.sweep("configs/paper.yaml", {"design.slip.1": [0.3, 0.4]},
    ...                       scheduler="none", cache="artifacts/doc-sweeps")
    >>> [r.status.value for r in res.results]
    ['certified', 'refused']
    """
    from slipbench.experiments import tasks

    runs_of = {"compare": compare, "runs": runs, "seed": seed, "controllers": controllers}
    executor = {"scheduler": scheduler, "workers": workers, "on_result": on_result}
    return tasks.sweep(config, grid, runs_of, executor, cache, force, overrides, metric)


def advise(config: ConfigLike):
    """Config changes that make a failing design certify (one key, else a whole vector, else two
    keys), best first, each checked by synth's own solve of its exact ``--set`` text (~12 s):
    ``Suggestion`` with ``.sets`` (``--set`` items), ``.set`` (joined), ``.why``, ``.mu``."""
    from slipbench.experiments.advice import advise as _advise

    if isinstance(config, Prepared):
        config = config.config
    elif isinstance(config, str | Path):
        config = _load_config(config)
    return _advise(config)  # not prepare(): a refused design has no spec to build


def export_law(
    source: CertifiedGains | ConfigLike,
    out_dir: Path | str | None = None,
    fmt: str = "c",
    *,
    precision: str = "double",
    prefix: str = "slipbench",
    node: str = "slipbench_controller",
    overrides: Mapping[str, Any] | Sequence[str] | None = None,
) -> ExportResult:
    """Export the certified law (42)-(44) as ``fmt``: ``"c"`` (C99, Makefile, CMake, test
    vectors; ``precision`` double or float), ``"ros2"`` (parameters of node ``node``) or
    ``"json"`` (read by :func:`load_law`).

    ``source`` is certified gains, an artefact (``.h5``, re-checked) or a config (with
    ``overrides``; its artefact is reused or synthesised first, as :func:`compare` does).
    ``out_dir`` defaults to ``out/<name>/export-<fmt>``; it is written atomically, and an
    unwritable one fails before any solve.  Returns an :class:`ExportResult`.
    """
    from slipbench.experiments import tasks

    options = {"precision": precision, "prefix": prefix, "node": node}
    return tasks.export(source, out_dir, fmt, options, overrides)


def describe_scheduler(scheduler: str | None, workers: int | None, command: str) -> str:
    """Where ``command`` (``"compare"`` or ``"sweep"``) runs with these options, for a progress
    line (``"serially"``, ``"on a local Dask cluster"``, ``"on ADDRESS"``); raises
    ``UsageError`` for options that do not fit together (``workers`` with an address)."""
    from slipbench.experiments.parallel import describe, resolve_scheduler

    return describe(resolve_scheduler(scheduler, workers, command))


def scheduler_warnings(
    scheduler: str | None, workers: int | None, chunk: int | None, command: str
) -> list[str]:
    """One line for each executor option ``command`` ignores with these options (``workers``
    without a local cluster, ``chunk`` without Dask); raises as :func:`describe_scheduler`."""
    from slipbench.experiments.parallel import resolve_scheduler, unused_options

    return unused_options(resolve_scheduler(scheduler, workers, command), workers, chunk)


def bag_target(
    path: Path | str,
    storage: str | None = None,
    *,
    force: bool = False,
    config=None,
):
    """The rosbag2 directory and storage ``CompareResult.write_bag(path, storage=storage,
    force=force)`` would write, checked without writing (``--bag``, before the simulation):
    ``(Path, "mcap" | "sqlite3")``; a ``.mcap``/``.db3`` suffix names the directory without it.
    With ``config`` (a validated config), its ``robot.wheel_radius`` is checked too (the bag's
    rad/s commands must be finite numbers).
    Raises ``UsageError`` (storage, wheel radius) or ``OutputError`` (exists without
    ``force``, not a bag).

    Examples
    --------
    >>> import slipbench.api
    >>> slipbench.api.bag_target("out/run.db3")
    (PosixPath('out/run'), 'sqlite3')
    """
    from slipbench.bags import bag_target as _bag_target
    from slipbench.bags import check_wheel_radius

    target = _bag_target(path, storage, force=force)
    if config is not None:
        check_wheel_radius(config.robot.wheel_radius, config.robot.max_wheel_speed)
    return target


def on_engine_note(listener: Callable[[str], None] | None) -> None:
    """Hand the one-line notes of the first-run engine policy to ``listener`` (None: the
    ``slipbench`` logger): a simulation ran the numpy reference loop because the compiled
    kernel is not in numba's cache yet (and where its background compile logs), or the kernel
    is being compiled in the foreground (``slipbench.closedloop.engine_policy``,
    ``SLIPBENCH_KERNEL``)."""
    from slipbench.closedloop.engine_policy import set_listener

    set_listener(listener)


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


def bench(
    config: Path | str,
    repeats: int = 3,
    *,
    log: Callable[[str], None] | None = None,
    smoke: bool = False,
):
    """Benchmark synth, re-solves, scheduling, the closed loop and compare (minutes): a
    ``BenchReport`` (``.figures``, ``.details``, ``.targets``, ``.smoke``, ``.to_json()``);
    ``log(line)``.  ``smoke``: every section once with tiny sizes and the current kernel cache
    (seconds; no robust synthesis): a check that it runs, whose figures are not measurements
    and whose targets are not judged (``met`` None)."""
    from slipbench.experiments.bench import run_bench

    return run_bench(Path(config), repeats, log=log or (lambda s: None), smoke=smoke)


def regress(
    configs: Sequence[Path | str] | None = None,
    store: Path | str = REGRESSION_STORE,
    *,
    update: bool = False,
    runs: int = REGRESSION_RUNS,
) -> list:
    """Re-run synth and a fixed-seed compare per stored case (``configs``, or every case in
    ``store``) and compare with the stored results
    (:data:`~slipbench.api.REGRESSION_TOLERANCES`); ``update``
    rewrites the stored files, ``runs`` is used for a new case.  Returns one ``CaseResult`` per
    case: ``.name``, ``.stored``, ``.now``, ``.drifts``."""
    from slipbench.experiments.regression import run_cases

    paths = [Path(c) for c in configs] if configs else None
    return run_cases(paths, Path(store), update=update, runs=runs)


def robustness(
    configs: Sequence[Path | str] | None = None,
    runs: int = 100,
    seed: int = 0,
    *,
    out: Path | str | None = None,
    log: Callable[[str], None] | None = None,
) -> list:
    """The slip-estimation study of the user guide (minutes): per config (default: the paper config
    at 0.1 s and 0.02 s, jackal, turtlebot3_burger) the nominal delta*, robust designs' mu
    against delta, and the closed loop of nominal vs robust designs under Gaussian and bounded
    estimate noise (``runs`` runs).  One ``CaseResult`` per case; with ``out``, writes
    ``robustness.md``, ``robustness.json`` and ``mu_vs_delta.png`` there, all or nothing."""
    from slipbench.experiments.robustness import RobustnessCase, default_cases, run_case
    from slipbench.io import staged_output
    from slipbench.report.robustness import write_robustness

    seed = check_seed(seed)
    cases = [RobustnessCase(Path(c).stem, str(c)) for c in configs] if configs else default_cases()
    for case in cases:  # every config validated before the first solve
        _load_config(case.config, case.overrides)
    if out is None:
        return [run_case(c, runs, seed, log or (lambda s: None)) for c in cases]
    with staged_output(Path(out)) as stage:
        results = [run_case(c, runs, seed, log or (lambda s: None)) for c in cases]
        write_robustness(results, stage)
    return results


def write_report(result, out_dir: Path | str, figures: Sequence[Path] = (), command: str = ""):
    """Write ``report.html`` (one self-contained file, with ``figures`` inlined and the
    ``command`` that made it) of a :class:`~slipbench.CompareResult`, :class:`SweepResult` or
    :class:`MarginsResult`."""
    from slipbench.io import write_text
    from slipbench.report.html import compare_report, sweep_report

    if isinstance(result, SweepResult):
        page = sweep_report(result, result.base, list(figures), command)
    elif isinstance(result, MarginsResult):
        from slipbench.report.html import margins_report

        page = margins_report(result, list(figures), command)
    else:
        page = compare_report(result, list(figures), command)
    return write_text(Path(out_dir) / "report.html", page)


def figure_pool(processes: int | None = None):
    """Worker processes that draw a compare's figures in parallel (a
    ``slipbench.report.figures.FigurePool``, a context manager): make it before the
    compare, so the workers import matplotlib meanwhile, and pass it to
    ``result.write(out, pool=pool)`` or ``result.plot(out, pool=pool)``.  Where forking is not
    safe (not Linux, threads running, one core) the figures are drawn in this process; the
    files are the same either way.

    Examples
    --------
    >>> import slipbench.api as api
    >>> with api.figure_pool() as pool:
    ...     res = api.compare("configs/paper.yaml", runs=2, controllers=["canudas"])
    ...     paths = res.plot("out/doc-figures", pool=pool)
    >>> [p.name for p in paths]
    ['xy.png', 'slip.png', 'errors.png', 'inputs.png', 'ellipsoid.png']
    """
    from slipbench.report.figures import FigurePool

    return FigurePool(processes)


def metrics_json(result: CompareResult) -> str:
    """The text of ``metrics.json`` of a :class:`~slipbench.CompareResult` (summaries and
    provenance)."""
    from slipbench.report.tables import metrics_json as _metrics_json

    return _metrics_json(result.summaries, result.meta())


def margins_json(result: MarginsResult) -> str:
    """The text of ``margins.json`` of a :class:`MarginsResult` (margins, evaluations and
    provenance)."""
    from slipbench.report.margins import margins_json as _margins_json

    return _margins_json(result)
