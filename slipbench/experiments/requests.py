"""Typed run requests: what a command asks of its runs, checked once where it enters (the API,
or the command line) and carried unchanged to the code that uses it.

:class:`MonteCarlo`
    How many runs, and the root seed of their noise.
:class:`Record`
    What the runs keep: the full traces of how many runs, and the figures' bands.
:class:`Executor`
    Where the runs go: this process, a new local Dask cluster, or a scheduler address (resolved,
    and an address probed, once, when the executor is made), with its warnings and description.
:class:`LogInput`
    A recorded run (a ``trace.csv``-layout CSV or a ROS 2 bag) to score, read by
    :meth:`LogInput.read`.
:class:`BagOutput`
    Where a compare's runs are written as a ROS 2 bag, checked before they are simulated.

Each is a frozen dataclass that checks itself when it is made (a
:class:`~slipbench.errors.UsageError` naming the option, what was expected and what was found), so
a request that exists is a valid one (diffrax's ``SaveAt``; Gymnasium's checks at ``make``).
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from slipbench.closedloop.engine.noise import check_seed
from slipbench.errors import UsageError
from slipbench.experiments.parallel import (
    DEFAULT_SCHEDULER,
    IN_PROCESS,
    describe,
    resolve_scheduler,
    unused_options,
)

if TYPE_CHECKING:
    from slipbench.closedloop.recorded import Table
    from slipbench.config import Config

__all__ = ["BagOutput", "Executor", "LogInput", "MonteCarlo", "Record", "pick"]

R = TypeVar("R")


def _at_least_one(value: Any, name: str, why: str = "") -> int:
    """``value`` as an int when it is an integer >= 1 (not a bool), else ``UsageError``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        msg = f"{name} must be an integer >= 1{why}, found {value!r}"
        raise UsageError(msg)
    if value < 1:
        msg = f"{name} must be >= 1{why}, found {value}"
        raise UsageError(msg)
    return int(value)


def pick(request: R | None, make: Callable[..., R], **options: Any) -> R:
    """``request`` when one is given, else ``make(**options)`` (the API's keyword form).

    An option counts as given when it is not None; giving both is a ``UsageError``, since one of
    them would be ignored.

    Examples
    --------
    >>> pick(None, MonteCarlo, runs=3, seed=1)
    MonteCarlo(runs=3, seed=1)
    >>> pick(MonteCarlo(3, 1), MonteCarlo, runs=4)
    Traceback (most recent call last):
    ...
    slipbench.errors.UsageError: runs: give it in the MonteCarlo request or as runs, not both
    """
    if request is None:
        return make(**options)
    given = [name for name, value in options.items() if value is not None]
    if given:
        msg = (
            f"{', '.join(given)}: give it in the {type(request).__name__} request or as "
            f"{', '.join(given)}, not both"
        )
        raise UsageError(msg)
    return request


@dataclass(frozen=True)
class MonteCarlo:
    """How many Monte Carlo runs, and the root seed of their noise.

    Run ``i``'s numbers are a function of ``(seed, i)`` (a counter-based generator), so the same
    request gives the same runs in any process, chunk or order.

    Attributes
    ----------
    runs : int
        Monte Carlo runs (>= 1).
    seed : int
        Root seed, an integer in [0, 2^64).

    Examples
    --------
    >>> from slipbench.experiments.requests import MonteCarlo
    >>> MonteCarlo(runs=100, seed=7)
    MonteCarlo(runs=100, seed=7)
    >>> MonteCarlo(runs=0)
    Traceback (most recent call last):
    ...
    slipbench.errors.UsageError: runs must be >= 1, found 0
    """

    runs: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "runs", _at_least_one(self.runs, "runs"))
        object.__setattr__(self, "seed", check_seed(self.seed))

    @classmethod
    def of(cls, config: Config, runs: int | None = None, seed: int | None = None) -> MonteCarlo:
        """``runs`` and ``seed``, each defaulting to the config's ``simulation`` section."""
        sim = config.simulation
        return cls(sim.runs if runs is None else runs, sim.seed if seed is None else seed)


@dataclass(frozen=True)
class Record:
    """What a compare keeps besides every run's metrics (neither changes a metric).

    Attributes
    ----------
    traces : int or None
        The runs whose full traces the result holds, the first ones (>= 1; run 0 draws the
        figures).  None: every run up to 1000 runs, else the first
        :data:`~slipbench.api.KEEP_TRACES`.  Without ``bands`` the simulation records no more
        traces than these (less work and memory).
    bands : bool
        Compute the figures' median and 5-95 % bands over every run (False: none, nothing to
        plot).

    Examples
    --------
    >>> from slipbench.experiments.requests import Record
    >>> Record(traces=1, bands=False)
    Record(traces=1, bands=False)
    """

    traces: int | None = None
    bands: bool = True

    def __post_init__(self) -> None:
        if self.traces is not None:
            why = " (Record.traces; run 0 draws the figures)"
            object.__setattr__(self, "traces", _at_least_one(self.traces, "keep", why))
        if not isinstance(self.bands, bool):
            msg = f"bands must be True or False, found {self.bands!r}"
            raise UsageError(msg)


@dataclass(frozen=True)
class Executor:
    """Where runs go (``slipbench.experiments.parallel``'s vocabulary), resolved once.

    Made, it has resolved ``scheduler`` and, for an address, connected to it (up to
    ``CONNECT_TIMEOUT_S``): a wrong address fails here,
    before any work, and nowhere again.

    Attributes
    ----------
    scheduler : str
        ``"none"`` (this process; None means it too), ``"local"`` (a new LocalCluster) or a Dask
        scheduler address (``tcp://host:8786``).
    workers : int or None
        Worker processes of a new LocalCluster (>= 1; default one per core).
    chunk : int or None
        Runs per Dask task of a compare (>= 1; default runs / (4 workers)).
    warnings : tuple of str
        One line for each option this scheduler ignores (``workers`` without a local cluster,
        ``chunk`` without Dask).
    description : str
        Where the work runs, for a progress line (``"serially"``, ``"on a local Dask
        cluster"``, ``"on ADDRESS"``).

    Examples
    --------
    >>> from slipbench.experiments.requests import Executor
    >>> Executor().description
    'serially'
    >>> Executor("none", workers=2).warnings
    ('--workers is ignored: it sizes a local cluster (--scheduler local)',)
    >>> Executor.of(command="sweep").scheduler  # each command's default
    'local'
    """

    scheduler: str | None = IN_PROCESS
    workers: int | None = None
    chunk: int | None = None
    warnings: tuple[str, ...] = field(init=False)
    description: str = field(init=False)

    def __post_init__(self) -> None:
        if self.chunk is not None:
            object.__setattr__(self, "chunk", _at_least_one(self.chunk, "chunk"))
        if self.workers is not None and not isinstance(self.workers, numbers.Integral):
            msg = f"--workers must be an integer >= 1, found {self.workers!r}"
            raise UsageError(msg)
        chosen = resolve_scheduler(self.scheduler, self.workers, "compare")  # probes an address
        object.__setattr__(self, "scheduler", chosen)
        notes = unused_options(chosen, self.workers, self.chunk)
        object.__setattr__(self, "warnings", tuple(notes))
        object.__setattr__(self, "description", describe(chosen))

    @classmethod
    def of(
        cls,
        scheduler: str | None = None,
        workers: int | None = None,
        chunk: int | None = None,
        *,
        command: str = "compare",
    ) -> Executor:
        """The executor of ``command`` (``"compare"``, ``"margins"`` or ``"sweep"``):
        ``scheduler`` None is that command's default (a local cluster for a sweep, else this
        process)."""
        chosen = DEFAULT_SCHEDULER[command] if scheduler is None else scheduler
        return cls(chosen, workers, chunk)

    @property
    def in_process(self) -> bool:
        """Whether the work runs in this process (no Dask)."""
        return self.scheduler == IN_PROCESS


@dataclass(frozen=True, eq=False)
class LogInput:
    """A recorded run to score: a CSV in the ``trace.csv`` layout, or a ROS 2 bag.

    Attributes
    ----------
    path : Path
        The log (a rosbag2 directory, a ``.mcap``/``.db3`` file, or a CSV).
    label : str or None
        Its column name (None or empty: the file's stem, :attr:`name`).
    topics : dict of str to str or None
        A bag's roles (``pose``, ``reference``, ``cmd``, ``slip``, ``slip_estimate``,
        ``lateral_skid``, and the raw sensor topics ``joint_state``, ``imu``, ``speed``) -> topic
        (None: the role's default); see ``slipbench.bags.read``.

    Examples
    --------
    >>> from slipbench.experiments.requests import LogInput
    >>> LogInput("out/run/trace.csv").name
    'trace'
    """

    path: Path
    label: str | None = None
    topics: Mapping[str, str | None] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))
        if self.label is not None and not isinstance(self.label, str):
            msg = f"--log-label: expected a column name (text), found {self.label!r}"
            raise UsageError(msg)
        object.__setattr__(self, "topics", dict(self.topics or {}))

    @classmethod
    def of(
        cls,
        path: Path | str | None,
        label: str | None = None,
        topics: Mapping[str, str | None] | None = None,
    ) -> LogInput | None:
        """The log of ``--include-log path`` (None without one; a label or topics without it are
        a ``UsageError``: they would be ignored)."""
        if path is not None:
            return cls(path, label, topics or {})
        given = [k for k, v in (topics or {}).items() if v is not None]
        if given or label is not None:
            option = "--log-topic" if given else "--log-label"
            msg = f"{option} is for a recorded run: it needs --include-log"
            raise UsageError(msg)
        return None

    @property
    def name(self) -> str:
        """The column name: ``label``, else the file's stem."""
        return self.label or self.path.stem

    def read(self, config: Config) -> Table:
        """The log's table (one-line errors naming the file, the line and the problem): a CSV,
        or a bag read with ``config``'s wheel base, wheel radius and trajectory
        (``slipbench.experiments.score.bag_log``)."""
        from slipbench.bags import is_bag
        from slipbench.closedloop.recorded import read_table
        from slipbench.experiments.score import LOG_COLUMNS, bag_log

        if is_bag(self.path):
            return bag_log(self.path, config, self.topics)
        given = [k for k, v in self.topics.items() if v is not None]
        if given:
            topics = ", ".join(given)
            msg = f"{self.path}: topics ({topics}) are for a ROS 2 bag; this log is a CSV file"
            raise UsageError(msg)
        return read_table(self.path, LOG_COLUMNS)


@dataclass(frozen=True)
class BagOutput:
    """Where ``CompareResult.write_bag`` writes: a rosbag2 directory and its storage, checked
    (without writing) when it is made, before any run is simulated.

    Attributes
    ----------
    path : Path
        The rosbag2 directory (``--bag out/run.mcap`` names ``out/run``).
    storage : str
        ``"mcap"`` or ``"sqlite3"``.
    force : bool
        Replace an existing bag.

    Examples
    --------
    >>> from slipbench.experiments.requests import BagOutput
    >>> BagOutput.of("out/run.db3")
    BagOutput(path=PosixPath('out/run'), storage='sqlite3', force=False)
    """

    path: Path
    storage: str
    force: bool = False

    @classmethod
    def of(
        cls,
        path: Path | str,
        storage: str | None = None,
        *,
        force: bool = False,
        config: Config | None = None,
    ) -> BagOutput:
        """The bag that ``path`` (a ``.mcap``/``.db3`` suffix names the directory without it)
        and ``storage`` mean; with ``config``, its wheel radius is checked too (the bag's rad/s
        commands must be finite).  ``UsageError`` (storage, wheel radius) or ``OutputError``
        (exists without ``force``, not a bag)."""
        from slipbench.bags import bag_target, check_wheel_radius

        target, chosen = bag_target(path, storage, force=force)
        if config is not None:
            check_wheel_radius(config.robot.wheel_radius, config.robot.max_wheel_speed)
        return cls(target, chosen, force)
