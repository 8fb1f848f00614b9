"""Score a recorded run (a log in the ``trace.csv`` layout) with the metrics of ``compare``.

A ROS 2 bag is a log too (:func:`bag_log`): its topics are read into the same table (see
:mod:`slipbench.bags.read`), with the config's trajectory as the reference when no
reference topic is given.

The log needs ``t,x,y,theta,x_ref,y_ref,theta_ref`` (true or best-estimate pose and the
reference, one row per sample, the last row the final pose); the wheel, input and slip
(``i_r, i_l, i_r_est, i_l_est``: ``slip_error_max``) columns are optional; a physical plant's
``lateral_skid`` column (its ``trace.csv``, a bag's ``lateral_skid`` topic) adds the physics
metrics ``slip_outside_range_fraction`` (of ``i_r, i_l`` against ``design.slip``) and
``lateral_skid_max``.  The true error is
recomputed from the poses by (6), so a ``trace.csv`` written by ``slipbench sim`` scores exactly
as ``compare`` scored that run.  A metric whose columns are missing, or that a log cannot tell
(``slip_clip_fraction``: the log holds the estimate after clipping; ``step_time_us``), is *not
available*, never zero.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.metrics import (
    ESTIMATOR_METRICS,
    METRICS,
    PHYSICS_METRICS,
    Summary,
    metrics_from_sums,
    trace_sums,
)
from slipbench.closedloop.recorded import Table, check_finite
from slipbench.closedloop.traces import (
    ESTIMATOR_TRACE_COLUMNS,
    LOG_COLUMNS,
    LOG_PAIRS,
    PHYSICS_TRACE_COLUMNS,
    MetricSpec,
    Traces,
    divergence_sample,
)
from slipbench.design import model

__all__ = [
    "BOUND_COLUMNS",
    "JUMP_FACTOR",
    "LOG_COLUMNS",
    "NEEDS",
    "RATE_RTOL",
    "ScoreResult",
    "bag_log",
    "config_reference",
    "run_score",
    "score_log",
    "score_prepared",
    "sensor_estimate",
    "summaries_of",
    "timing_warnings",
]

#: Metric -> the optional columns it needs (None: a log cannot give it).
NEEDS: dict[str, tuple[str, ...] | None] = {
    "wheel_tv": LOG_PAIRS["wheels"],
    "virtual_tv": LOG_PAIRS["u"],
    "saturation_fraction": LOG_PAIRS["cmd"],
    "slip_error_max": ("i_r", "i_l", "i_r_est", "i_l_est"),
    "slip_clip_fraction": None,
    "step_time_us": None,
}
#: The columns of a slip estimator's bound (a ``trace.csv`` of ``simulation.estimator: ekf |
#: interval``, or of a bag's raw sensor topics): with them the log also scores
#: :data:`ESTIMATOR_METRICS`, those of the estimate's error only with the slips too.
BOUND_COLUMNS = tuple(ESTIMATOR_TRACE_COLUMNS)
for _name in ESTIMATOR_METRICS:  # the bound alone says where the certificate's assumption held
    NEEDS[_name] = BOUND_COLUMNS
for _name in ("slip_bound_exceeded_fraction", "slip_error_rms"):  # these need the truth too
    NEEDS[_name] = ("i_r", "i_l", "i_r_est", "i_l_est", *BOUND_COLUMNS)
#: The column of a physical plant's sideways skid (its ``trace.csv``; a bag's
#: ``lateral_skid`` topic): with it, the log also scores :data:`PHYSICS_METRICS`.
SKID_COLUMNS = tuple(PHYSICS_TRACE_COLUMNS)
NEEDS["slip_outside_range_fraction"] = ("i_r", "i_l", *SKID_COLUMNS)
NEEDS["lateral_skid_max"] = SKID_COLUMNS


#: A log's median time step may differ from the config's sample_time by this share (relative)
#: before ``timing_warnings`` warns.
RATE_RTOL = 0.01
#: A time step longer than this many median steps is a jump in the log's time.
JUMP_FACTOR = 10.0


def timing_warnings(table: Table, sample_time: float) -> tuple[str, ...]:
    """What a log's time column says against the config's ``sample_time`` T_m [s], one line
    each: a median step that differs from T_m by more than :data:`RATE_RTOL`, and steps longer
    than :data:`JUMP_FACTOR` median steps (a jump).  The log is scored either way; the lines
    say why its metrics may not be comparable with ``compare``'s (which are per sample of T_m).
    """
    t = np.asarray(table.columns["t"], dtype=float)
    dt = np.diff(t)  # the reader checked that t is finite and strictly increases
    step = float(np.median(dt))
    out = []
    if abs(step - sample_time) > RATE_RTOL * sample_time:
        out.append(
            f"{table.source}: its time step {step:.6g} s (median) differs from sample_time "
            f"{sample_time:.6g} s of the config: the metrics count the log's samples, the "
            "design's certificate is for sample_time"
        )
    jumps = np.flatnonzero(dt > JUMP_FACTOR * step)
    if jumps.size:
        k = int(jumps[np.argmax(dt[jumps])])
        out.append(
            f"{table.source}: its time jumps by {dt[k]:.6g} s at {table.row_name} "
            f"{int(table.lines[k + 1])} "
            f"({jumps.size} step(s) longer than {JUMP_FACTOR:g} x the median {step:.6g} s): "
            "iae_e_y weighs each step by its length, the other metrics count samples"
        )
    return tuple(out)


def config_reference(config, t: NDArray) -> NDArray:
    """The config's reference poses (n, 3) at a log's times ``t`` (n,) [s] from its first
    sample: the trajectory's wheel speeds at ``t[:-1]``, integrated exactly (zero-order hold)
    over the log's own steps from the origin with heading 0, as the simulator integrates them
    over T_m (a log at T_m gets the poses a ``trace.csv`` holds)."""
    from slipbench.closedloop import trajectories

    robot = config.robot
    ref = trajectories.reference_wheels(
        config.trajectory,
        t[:-1],
        robot.wheel_base,
        config.design.wheel_speed_ref,
        robot.wheel_radius,
    )
    return trajectories.reference_poses(ref, np.diff(t), robot.wheel_base)


def bag_log(path, config, topics: Mapping[str, str | None] | None = None) -> Table:
    """A ROS 2 bag as a log table (:func:`slipbench.bags.read.log_table`), with the
    ``config``'s wheel base, wheel radius and (without a reference topic) trajectory; a note
    when the log outlasts the trajectory.  With raw sensor topics among ``topics``
    (``joint_state``, ``imu``, ``speed``), the config's slip estimator runs on them
    (:func:`sensor_estimate`): the table gets its estimate and bound."""
    from slipbench.bags import LogTopics, log_table
    from slipbench.closedloop import trajectories
    from slipbench.errors import UsageError

    if config is None:  # pragma: no cover - the API passes it
        msg = "a bag log needs the config (its wheel base and reference)"
        raise UsageError(msg)
    roles = LogTopics.of(topics)
    robot = config.robot
    table = log_table(
        path,
        roles,
        wheel_base=robot.wheel_base,
        wheel_radius=robot.wheel_radius,
        reference=lambda t: config_reference(config, t),
        estimate=sensor_estimate(config, roles),
    )
    if roles.reference is None:
        length = trajectories.duration_of(config.trajectory)
        covered = float(table.columns["t"][-1])
        if covered > length + 0.5 * config.sample_time:
            note = (
                f"{table.source}: the log covers {covered:.6g} s, the config's trajectory "
                f"{length:.6g} s: its reference is continued past its end (give "
                "--reference-topic, or a trajectory as long as the log)"
            )
            table = replace(table, notes=(*table.notes, note))
    return table


def sensor_estimate(config, roles=None):
    """The slip estimator of ``config`` (``simulation.estimator``: ekf or interval, with its
    ``simulation.sensors`` and ``estimator_options``) as a bag log's ``estimate``
    (:func:`slipbench.bags.read.log_table`): run on the raw sensor topics
    (:func:`slipbench.closedloop.estimators.replay.replay`), it gives the columns
    ``i_r_est, i_l_est`` (clipped into ``design.slip``, as the closed loop clips them) and
    ``i_r_bound, i_l_bound`` (:data:`BOUND_COLUMNS`) at the log's times, and a note when control
    samples had no wheel speed.

    With sensor topics among ``roles`` and the oracle, a :class:`~slipbench.errors.UsageError`
    (before the bag is read): the oracle reads the true slip, no sensor.
    """
    from slipbench.bags.read import SENSOR_ROLES
    from slipbench.closedloop.estimators import replay
    from slipbench.errors import UsageError
    from slipbench.export.estimatordata import estimator_data

    given = roles is not None and any(getattr(roles, r) is not None for r in SENSOR_ROLES)
    data = estimator_data(config) if given else None
    if given and data is None:
        msg = (
            "raw sensor topics need a slip estimator that reads sensors: set "
            "simulation.estimator to ekf or interval (score --estimator), found "
            f"{config.simulation.estimator}"
        )
        raise UsageError(msg)
    box = tuple(float(v) for v in config.design.slip)

    def estimate(samples, times_ns):
        out = replay.replay(data.params, data.sensors, samples, times_ns, box)
        names = ("i_r_est", "i_l_est", *BOUND_COLUMNS)
        values = (out.estimate[:, 0], out.estimate[:, 1], out.bound[:, 0], out.bound[:, 1])
        notes = []
        if out.without_wheels:
            notes.append(
                f"{out.without_wheels} of {out.samples - 1} control samples of "
                f"{config.sample_time:g} s have no wheel speed: their gyro and speed are not "
                f"used, the {config.simulation.estimator} estimator only predicts there"
            )
        return dict(zip(names, values, strict=True)), notes

    return estimate if given else None


def _pair(table: Table, names: tuple[str, str], n: int) -> NDArray:
    if table.has(*names):
        return np.stack([table.columns[c][:n] for c in names], axis=-1)[:, None, :]
    return np.full((n, 1, 2), np.nan)


def score_log(
    table: Table, spec: MetricSpec, slip_range: tuple[float, float] | None = None
) -> dict[str, float | None]:
    """Every metric of :data:`METRICS` for the logged run; None where not available.  A log
    with a slip estimator's bound (:data:`BOUND_COLUMNS`) also has
    :data:`~slipbench.closedloop.metrics.ESTIMATOR_METRICS` (against ``spec.slip_tolerance``);
    a physical plant's log (its ``lateral_skid`` column, :data:`SKID_COLUMNS`) also has
    :data:`~slipbench.closedloop.metrics.PHYSICS_METRICS` (``slip_outside_range_fraction``
    against ``slip_range`` and with the slips ``i_r, i_l``: n/a without them).

    Parameters
    ----------
    table : Table
        The log (:func:`slipbench.closedloop.recorded.read_table` with :data:`LOG_COLUMNS`).
    spec : MetricSpec
        P, the state box, v^M and the divergence limit (the log is cut at the sample a
        simulated run would have been stopped); the time steps are the log's own.
    slip_range : (float, float), optional
        ``design.slip`` ``[i^m, i^M]`` [-]: the range the measured slips of a physical plant's
        log are counted outside of (as the simulation counts them; None: n/a).
    """
    check_finite(table, LOG_COLUMNS)
    c = table.columns
    pose = np.stack([c["x"], c["y"], c["theta"]], axis=-1)
    ref = np.stack([c["x_ref"], c["y_ref"], c["theta_ref"]], axis=-1)
    e = model.tracking_error(ref, pose)  # (N + 1, 3)
    n_samples = e.shape[0]
    N = n_samples - 1
    diverged_at = int(divergence_sample(e, spec.divergence_limit))
    e = e.copy()
    e[diverged_at + 1 :] = np.nan  # as the simulator: the crossing sample is kept
    t = c["t"]
    tr = Traces(
        t=t,
        pose=pose[:, None, :],
        ref_pose=ref,
        e_true=e[:, None, :],
        e_meas=np.full((N, 1, 3), np.nan),
        ref_wheels=np.full((N, 2), np.nan),
        slip=_pair(table, ("i_r", "i_l"), N),
        slip_est=_pair(table, ("i_r_est", "i_l_est"), N),
        u=_pair(table, LOG_PAIRS["u"], N),
        cmd=_pair(table, LOG_PAIRS["cmd"], N),
        wheels=_pair(table, LOG_PAIRS["wheels"], N),
        slip_clipped=np.zeros(1, dtype=np.int64),
        diverged_at=np.array([diverged_at]),
        controller_s=float("nan"),
        controller="log",
        seed=0,
        slip_bound=_pair(table, BOUND_COLUMNS, N) if table.has(*BOUND_COLUMNS) else None,
    )
    physical = table.has(*SKID_COLUMNS)
    if physical:
        tr = replace(
            tr,
            lateral_skid=np.array(c["lateral_skid"][:N], dtype=float)[:, None],
            slip_outside=np.zeros(1, dtype=np.int64),  # counted below, over the finite slips
        )
    after = np.arange(N) >= diverged_at  # inputs after the stop do not count either
    for arr in (tr.u, tr.cmd, tr.wheels, tr.slip_est, tr.slip_bound, tr.lateral_skid):
        if arr is not None:
            arr[after] = np.nan
    sums = trace_sums(tr, spec)
    dt = np.diff(t)
    T = float(np.median(dt))
    values = metrics_from_sums(sums, float("nan"), T)
    # iae with the log's own steps (equal to T * sum when the rate is uniform)
    ey = np.abs(e[:-1, 1])
    values["iae_e_y"] = np.array([np.nansum(ey * dt)])
    if physical:
        values["slip_outside_range_fraction"] = _outside_fraction(tr.slip[:, 0], after, slip_range)
    out: dict[str, float | None] = {}
    names = (
        *METRICS,
        *(PHYSICS_METRICS if physical else ()),
        *(ESTIMATOR_METRICS if tr.slip_bound is not None else ()),
    )
    for name in names:
        needs = NEEDS.get(name, ())
        available = needs is not None and table.has(*needs)
        if name == "slip_outside_range_fraction":
            available = available and slip_range is not None
        out[name] = float(values[name][0]) if available else None
    return out


def _outside_fraction(
    slip: NDArray, after: NDArray, slip_range: tuple[float, float] | None
) -> NDArray:
    """The share of the (step, wheel) slips (N, 2) up to the stop (``after``: the steps
    after it) outside ``slip_range``, over the steps with both slips finite, as the simulation
    counts a physical plant's (its steps with a finite command); (1,), NaN without a range."""
    if slip_range is None:
        return np.array([np.nan])
    lo, hi = slip_range
    live = ~after & np.isfinite(slip).all(axis=-1)
    outside = ((slip < lo) | (slip > hi))[live].sum()
    return np.array([outside / (2 * max(int(live.sum()), 1))])


def summaries_of(values: dict[str, float | None]) -> dict[str, Summary]:
    """One run as the summaries a table shows: its value, no interval; ``runs`` 0 when not
    available (shown as n/a)."""
    nan = float("nan")
    return {
        m: Summary(nan, nan, nan, nan, 0) if v is None else Summary(v, nan, nan, nan, 1)
        for m, v in values.items()
    }


def score_prepared(prep, gains, table: Table) -> dict[str, float | None]:
    """:func:`score_log` with the state box, v^M, divergence limit and slip range
    (``design.slip``) of a prepared experiment and the ellipsoid of its certified ``gains``."""
    spec, limit = prep.spec, prep.config.simulation.divergence_limit
    bound = table.has(*BOUND_COLUMNS)  # an estimator's bound, held to the design's delta*
    tolerance = float(gains.slip_error_tolerated) if bound else math.inf
    metric = MetricSpec.of(
        gains.P, spec.error_max, spec.max_wheel_speed, spec.sample_time, limit, tolerance
    )
    lo, hi = (float(v) for v in prep.config.design.slip)
    return score_log(table, metric, (lo, hi))


def scored_log(prep, gains, table: Table) -> tuple[dict[str, float | None], tuple[str, ...]]:
    """:func:`score_prepared`'s metrics of a log, and its warnings: what reading it assumed
    (``table.notes``) and what its time column says against the config's sample time
    (:func:`timing_warnings`)."""
    warnings = table.notes + timing_warnings(table, prep.spec.sample_time)
    return score_prepared(prep, gains, table), warnings


def run_score(prep, gains, log) -> ScoreResult:
    """Score the recorded run ``log`` (a :class:`~slipbench.experiments.requests.LogInput`)
    against ``prep`` (prepared for its design) and ``gains`` (as
    :func:`~slipbench.experiments.obtain.obtain_gains` takes them): the log is read first, so a
    bad one fails before any solve."""
    from slipbench.experiments.obtain import obtain_gains

    table = log.read(prep.config)
    certified, note = obtain_gains(prep, gains)
    values, warnings = scored_log(prep, certified, table)
    return ScoreResult(values, certified.mu, log.name, str(log.path), prep.name, note, warnings)


@dataclass(frozen=True, eq=False)
class ScoreResult:
    """The metrics of :func:`slipbench.api.compare` for one recorded run.

    Attributes
    ----------
    values : mapping of str to float or None
        Metric -> value (None: not available from this log), in the order of ``METRICS``.
    mu : float
        The certified bound of the design whose ellipsoid ``ellipsoid_fraction`` uses.
    label : str
        The column name (default: the log's stem).
    log : str
        The log's path.
    config : str
        The config's name.
    note : str
        How the gains were obtained when they were synthesised first (else empty).
    warnings : tuple of str
        What the log's time column says against the config (``timing_warnings``), one
        line each, for the caller to print.
    """

    values: Mapping[str, float | None]
    mu: float
    label: str
    log: str
    config: str
    note: str = ""
    warnings: tuple[str, ...] = ()

    @property
    def missing(self) -> list[str]:
        """The metrics this log cannot give."""
        return [k for k, v in self.values.items() if v is None]

    def table(self, title: str | None = None) -> str:
        """The metrics as a markdown table (as ``compare`` prints them; n/a: not available)."""
        from slipbench.report.tables import metrics_markdown

        if title is None:
            title = (
                f"{self.label}: recorded run {self.log}, scored against {self.config} "
                f"(mu = {self.mu:.6g})"
            )
        return metrics_markdown({self.label: summaries_of(dict(self.values))}, title)

    def to_json(self) -> dict:
        """The JSON object of ``slipbench score --json`` (units, and null for n/a)."""
        return {
            "log": self.log,
            "label": self.label,
            "config": self.config,
            "mu": self.mu,
            "units": {
                **{k: u for k, (u, _) in METRICS.items()},
                **{k: u for k, (u, _) in PHYSICS_METRICS.items() if k in self.values},
                **{k: u for k, (u, _) in ESTIMATOR_METRICS.items() if k in self.values},
            },
            "metrics": {
                k: (None if v is None or math.isnan(v) else v) for k, v in self.values.items()
            },
        }

    def _repr_markdown_(self) -> str:
        return self.table()
