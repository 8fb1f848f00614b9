"""What a closed loop records, and the rules for reading it (a leaf: no other slipbench module
but :mod:`slipbench.io`).

- :class:`Traces`: time-major traces of a batch of runs, and :func:`first_runs`;
- :class:`RunSums` and :data:`SUM_COLUMNS`: the per-run sums every metric is a function of;
- :class:`MetricSpec`: what scoring a run needs besides its traces (P, error_max, v^M, T and
  the divergence limit), one value for the simulation, the metrics and the log scorer;
- :func:`within_limit` and :func:`divergence_sample`: the divergence rule, the one place it is
  written (the numpy loop, the compiled kernel and the log scorer call it);
- the ``trace.csv`` layout (:data:`TRACE_COLUMNS`, :func:`trace_rows`, :func:`write_trace_csv`)
  and the columns a recorded log must or may have (:data:`LOG_COLUMNS`, :data:`LOG_PAIRS`).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ENGINES",
    "ESTIMATOR_SUM_COLUMNS",
    "ESTIMATOR_TRACE_COLUMNS",
    "LOG_COLUMNS",
    "LOG_PAIRS",
    "N_SUMS",
    "PHYSICS_SUM_COLUMNS",
    "PHYSICS_TRACE_COLUMNS",
    "SUM_COLUMNS",
    "TRACE_COLUMNS",
    "MetricSpec",
    "RunSums",
    "Traces",
    "divergence_sample",
    "first_runs",
    "format_number",
    "sum_index",
    "trace_columns",
    "trace_rows",
    "within_limit",
    "write_trace_csv",
]

#: Which loop produced a :class:`Traces`: the compiled kernel, the numpy reference, or MuJoCo's
#: (:mod:`slipbench.closedloop.plants.mujoco`, ``simulation.plant: mujoco``).
ENGINES = ("compiled", "numpy", "mujoco")

#: Columns of the per-run sums a closed loop streams (:class:`RunSums`); every metric but the
#: timing is a function of these, so a run's traces need not be kept to score it.
SUM_COLUMNS = (
    "sq_e_x",  # sum of e_x^2 over the samples 0..N (NaN skipped)
    "sq_e_y",
    "sq_e_theta",
    "max_abs_e_x",  # over the finite samples (-inf if none)
    "max_abs_e_y",
    "max_abs_e_theta",
    "abs_e_y",  # sum of |e_y| over the samples 0..N-1 (NaN skipped)
    "valid",  # samples with a finite error
    "last_e_x",  # the last finite sample (sample 0 if none)
    "last_e_y",
    "last_e_theta",
    "inside",  # finite samples with e'Pe <= 1
    "violating",  # finite samples with some |e_i| > error_max_i
    "cmd_valid",  # steps with a finite command
    "saturated",  # (step, wheel) commands outside [0, v^M]
    "wheel_tv",  # sum of |v_k - v_(k-1)| over both applied wheel speeds (NaN skipped)
    "virtual_tv",  # the same for u_1 and u_2
    "max_abs_slip_error",  # largest |i_est - i| over the steps and both wheels (-inf if none)
    "started_inside",  # 1 when sample 0 is finite with e'Pe <= 1, else 0
    "left_ellipsoid",  # 1 when it started inside and a later sample up to the stop is not
)
#: Number of :data:`SUM_COLUMNS`.
N_SUMS = len(SUM_COLUMNS)
#: Columns of :attr:`RunSums.physics`, the sums only a physical plant
#: (:mod:`slipbench.closedloop.plants`) has, whose slip is measured, not given.
PHYSICS_SUM_COLUMNS = (
    "slip_outside",  # (step, wheel) measured slips outside the design range (finite steps)
    "max_lateral_skid",  # largest sideways skid speed over the steps [m/s] (-inf if none)
)


#: Columns of :attr:`RunSums.estimator`, the sums only a slip estimator's runs have
#: (``simulation.estimator: ekf | interval``): its bound ``delta(k)`` on the error of the
#: estimate the controllers got, per sample (the larger wheel's), against the design's delta*
#: (:attr:`MetricSpec.slip_tolerance`), over the samples up to the stop.  An infinite bound is
#: a void one (the interval's assumptions broke).
ESTIMATOR_SUM_COLUMNS = (
    "bound_samples",  # samples with a bound (not NaN)
    "bound_void",  # of them, those whose bound is infinite (void)
    "bound_within",  # of them, those with delta(k) <= delta* on both wheels
    "bound_sum",  # sum of the larger wheel's finite delta(k)
    "bound_scored",  # samples with a finite bound, estimate and slip
    "bound_exceeded",  # of them, those with |i_est - i| > delta(k) on some wheel
    "slip_samples",  # samples with a bound and a finite estimate and slip
    "sq_slip_error",  # sum of (i_est - i)^2 over those samples and both wheels
)


def sum_index(name: str) -> int:
    """The column of ``name`` in :data:`SUM_COLUMNS` (a triple ``*_e_x, *_e_y, *_e_theta``
    starts at the index of its ``_e_x`` column)."""
    return SUM_COLUMNS.index(name)


class MetricSpec(NamedTuple):
    """What scoring a run needs besides its traces (the compiled kernel takes it as it is).

    Attributes
    ----------
    P : (3, 3) array
        Ellipsoid matrix of the design (``ellipsoid_fraction``, ``ellipsoid_exit_fraction``).
    error_max : (3,) array
        State box [m, m, rad] (``state_violation_fraction``).
    max_wheel_speed : float
        v^M [m/s] (``saturation_fraction``).
    sample_time : float
        T_m [s] (``iae_e_y``, ``step_time_us``).
    divergence_limit : float
        A run whose error norm exceeds this is stopped [m, rad] (:func:`within_limit`).
    slip_tolerance : float
        delta* [-], the slip estimate error the design tolerates: a slip estimator's bound is
        held to it (:data:`ESTIMATOR_SUM_COLUMNS`); ``inf`` when no estimator runs.
    """

    P: NDArray
    error_max: NDArray
    max_wheel_speed: float
    sample_time: float
    divergence_limit: float
    slip_tolerance: float = math.inf

    @classmethod
    def of(
        cls,
        P,
        error_max,
        max_wheel_speed,
        sample_time,
        divergence_limit,
        slip_tolerance=math.inf,
    ) -> MetricSpec:
        """A spec with float arrays (C order) and floats, as the kernel is compiled for."""
        return cls(
            np.array(P, dtype=float, order="C"),
            np.array(error_max, dtype=float, order="C"),
            float(max_wheel_speed),
            float(sample_time),
            float(divergence_limit),
            float(slip_tolerance),
        )


def within_limit(e_x, e_y, e_theta, limit):
    """The divergence rule: True where ``|e| <= limit``, False beyond it or when ``e`` is not
    finite (NaN compares false).  Scalars or arrays (numpy broadcasting); the compiled kernel
    compiles this function itself, so the three loops share one rule.

    After editing it, clear the numba cache (``NUMBA_CACHE_DIR``): numba's cache checks the
    kernel's own file only.
    """
    return e_x * e_x + e_y * e_y + e_theta * e_theta <= limit * limit


def divergence_sample(e: NDArray, limit: float) -> NDArray:
    """The first sample of ``e`` (N + 1, ..., 3) beyond the limit, ``N + 1`` where there is
    none (the convention of :attr:`Traces.diverged_at`); shape ``e.shape[1:-1]``.  A finite
    error whose square overflows is beyond any limit (no warning: that overflow is the
    answer)."""
    with np.errstate(over="ignore"):
        beyond = ~within_limit(e[..., 0], e[..., 1], e[..., 2], limit)
    return np.where(beyond.any(axis=0), beyond.argmax(axis=0), e.shape[0])


@dataclass(frozen=True, eq=False)
class RunSums:
    """What a closed loop accumulates per run, for
    :func:`~slipbench.closedloop.metrics.metrics_from_sums`.

    Attributes
    ----------
    values : (n, N_SUMS) array
        The sums of :data:`SUM_COLUMNS`.
    clipped : (n,) int array
        Slip estimates clipped into the design box.
    diverged_at : (n,) int array
        The sample that left the divergence limit, N + 1 for runs that finished.
    steps : int
        N.
    physics : (n, 2) array or None
        The sums of :data:`PHYSICS_SUM_COLUMNS` (a physical plant's runs); None for the
        kinematic plant and recorded logs.
    estimator : (n, 8) array or None
        The sums of :data:`ESTIMATOR_SUM_COLUMNS` (a slip estimator's runs, or a log with its
        bound); None for the oracle.
    """

    values: NDArray
    clipped: NDArray
    diverged_at: NDArray
    steps: int
    physics: NDArray | None = None
    estimator: NDArray | None = None

    @property
    def runs(self) -> int:
        return int(self.values.shape[0])


@dataclass(frozen=True, eq=False)
class Traces:
    """Time-major traces of a batch of runs (axis 0 time, axis 1 run).

    Attributes
    ----------
    t : (N + 1,) array
        ``t_0 .. t_N`` [s].
    pose : (N + 1, n, 3) array
        True pose [m, m, rad].
    ref_pose : (N + 1, 3) array
        Reference pose.
    e_true : (N + 1, n, 3) array
        True tracking error (6) (reference vs true pose).
    e_meas : (N, n, 3) array
        Error the controller saw (from the measured pose).
    ref_wheels : (N, 2) array
        Reference wheel speeds [m/s].
    slip, slip_est : (N, n, 2) arrays
        True slip and the clipped estimate [-].
    u : (N, n, 2) array
        Virtual inputs (8)(9) of the command [m/s, rad/s].
    cmd, wheels : (N, n, 2) arrays
        Commanded (before saturation) and applied wheel speeds [m/s].
    slip_clipped : (n,) int array
        Number of (step, wheel) slip estimates clipped into the design box.
    diverged_at : (n,) int array
        Index of the sample whose true error left the limit (kept in the traces; everything
        after it is NaN); ``N + 1`` for runs that finished.
    controller_s : float
        Wall time [s] of the controller calls (numpy loop) or of the compiled loop, plant
        included (its compile or cache load excluded), over every run.
    controller : str
        The controller's name.
    seed : int
        Root seed of the runs.
    sums : RunSums or None
        The per-run sums of every run, also of runs whose traces were not kept; None when the
        simulation was given no ``metric_spec``.
    engine : {"compiled", "numpy", "mujoco"}
        The loop that actually ran (a controller the kernel cannot run falls back to numpy;
        the MuJoCo plant has its own loop).
    motor : (N, n, 2) array or None
        Delivered rim speeds at the *end* of each sample [m/s]
        (:mod:`slipbench.closedloop.plant`: after the radius scale and the motor lag; equal to
        ``wheels`` in the ideal plant; MuJoCo's rim speeds ``r dphi/dt`` on its plant); None
        where unknown (a recorded log): ``wheels`` stands in.
    lateral_skid : (N, n) array or None
        A physical plant's sideways skid speed over each sample [m/s]: the mean speed of the
        axle's centre along the body's y axis, in absolute value (the model (3) has none);
        None for the kinematic plant.  ``slip`` then holds the measured slip.
    slip_outside : (n,) int array or None
        A physical plant's number of (step, wheel) measured slips outside the design range
        ``design.slip``; None for the kinematic plant.
    slip_bound : (N, n, 2) array or None
        A slip estimator's bound on the error of the estimate the controllers got at each
        sample, per wheel [-] (:mod:`slipbench.closedloop.estimators.sensing`: ``delta(k)``);
        None for the oracle.
    """

    t: NDArray
    pose: NDArray
    ref_pose: NDArray
    e_true: NDArray
    e_meas: NDArray
    ref_wheels: NDArray
    slip: NDArray
    slip_est: NDArray
    u: NDArray
    cmd: NDArray
    wheels: NDArray
    slip_clipped: NDArray
    diverged_at: NDArray
    controller_s: float
    controller: str
    seed: int
    sums: RunSums | None = None
    engine: str = "numpy"
    motor: NDArray | None = None
    lateral_skid: NDArray | None = None
    slip_outside: NDArray | None = None
    slip_bound: NDArray | None = None

    @property
    def steps(self) -> int:
        return int(self.e_meas.shape[0])

    @property
    def runs(self) -> int:
        return int(self.e_meas.shape[1])

    @property
    def diverged(self) -> NDArray:
        return self.diverged_at <= self.steps

    def write_csv(self, path, run: int = 0) -> Path:
        """Write run ``run`` as ``trace.csv`` (:func:`trace_columns`, one row per sample);
        returns the path."""
        return write_trace_csv(path, self, run)


def first_runs(tr: Traces, keep: int) -> Traces:
    """The traces of runs 0 .. keep - 1 (the sums stay those of every run)."""
    per_run = (
        "pose",
        "e_true",
        "e_meas",
        "slip_est",
        "u",
        "cmd",
        "wheels",
        "slip",
        "motor",
        "lateral_skid",
        "slip_bound",
    )
    cut = {  # copies: a view would keep every run's traces alive
        name: np.ascontiguousarray(a[:, :keep])
        for name in per_run
        if (a := getattr(tr, name)) is not None
    }
    outside = None if tr.slip_outside is None else tr.slip_outside[:keep]
    return replace(
        tr,
        **cut,
        slip_clipped=tr.slip_clipped[:keep],
        diverged_at=tr.diverged_at[:keep],
        slip_outside=outside,
    )


#: Columns of ``trace.csv``, one row per sample (:func:`trace_rows`).
TRACE_COLUMNS = [
    "t",
    "x",
    "y",
    "theta",
    "x_ref",
    "y_ref",
    "theta_ref",
    "e_x",
    "e_y",
    "e_theta",
    "v_r_ref",
    "v_l_ref",
    "i_r",
    "i_l",
    "i_r_est",
    "i_l_est",
    "u1",
    "u2",
    "v_r_cmd",
    "v_l_cmd",
    "v_r",
    "v_l",
    "v_r_motor",
    "v_l_motor",
]

#: The column a physical plant's ``trace.csv`` has after :data:`TRACE_COLUMNS` (the kinematic
#: plant's has none): :attr:`Traces.lateral_skid` [m/s].
PHYSICS_TRACE_COLUMNS = ["lateral_skid"]

#: The columns a slip estimator's ``trace.csv`` has after those of the plant: its bound
#: :attr:`Traces.slip_bound` per wheel [-] (the oracle's has none).
ESTIMATOR_TRACE_COLUMNS = ["i_r_bound", "i_l_bound"]

#: Columns a recorded log (``slipbench score``) must have: the true or best-estimate pose and
#: the reference, one row per sample, the last row the final pose.
LOG_COLUMNS = ("t", "x", "y", "theta", "x_ref", "y_ref", "theta_ref")
#: Optional column pairs of a log: applied wheel speeds, virtual inputs, commands.
LOG_PAIRS = {
    "wheels": ("v_r", "v_l"),
    "u": ("u1", "u2"),
    "cmd": ("v_r_cmd", "v_l_cmd"),
}


def format_number(x: float | None) -> str:
    """Fixed, locale-free formatting (``%.10g``, ``nan``) so equal numbers give equal bytes."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "nan"
    return f"{x:.10g}"


def trace_columns(tr: Traces) -> list[str]:
    """The columns of ``tr``'s ``trace.csv``: :data:`TRACE_COLUMNS`, then
    :data:`PHYSICS_TRACE_COLUMNS` for a physical plant's traces (``lateral_skid`` set), then
    :data:`ESTIMATOR_TRACE_COLUMNS` for a slip estimator's (``slip_bound`` set)."""
    return (
        TRACE_COLUMNS
        + (PHYSICS_TRACE_COLUMNS if tr.lateral_skid is not None else [])
        + (ESTIMATOR_TRACE_COLUMNS if tr.slip_bound is not None else [])
    )


def trace_rows(tr: Traces, run: int = 0) -> NDArray:
    """The :func:`trace_columns` of one run as an (N + 1, 24) array (25 on a physical plant,
    its last column the lateral skid; 2 more with a slip estimator, its bound), one row per
    sample.

    Row N holds the final pose (t_N, x, y, theta and the reference), so a log scored by
    ``slipbench score`` covers the same N + 1 samples of the true error as ``compare``; its
    other columns (no step is taken from it) are NaN.  ``v_r``, ``v_l`` are the applied
    (delayed, ramped, saturated) speeds of the sample, ``v_r_motor``, ``v_l_motor`` the rim
    speeds delivered at its end (:attr:`Traces.motor`; ``v_r``, ``v_l`` when unknown).
    """
    N = tr.steps
    steps = np.column_stack(
        [
            tr.t[:N],
            tr.pose[:N, run],
            tr.ref_pose[:N],
            tr.e_meas[:, run],
            tr.ref_wheels,
            tr.slip[:, run],
            tr.slip_est[:, run],
            tr.u[:, run],
            tr.cmd[:, run],
            tr.wheels[:, run],
            (tr.wheels if tr.motor is None else tr.motor)[:, run],
            *([] if tr.lateral_skid is None else [tr.lateral_skid[:, run]]),
            *([] if tr.slip_bound is None else [tr.slip_bound[:, run]]),
        ]
    )
    last = np.full((1, steps.shape[1]), np.nan)
    last[0, : len(LOG_COLUMNS)] = [tr.t[N], *tr.pose[N, run], *tr.ref_pose[N]]
    return np.vstack([steps, last])


def write_trace_csv(path: Path | str, tr: Traces, run: int = 0) -> Path:
    """Write run ``run`` of ``tr`` as ``trace.csv`` atomically; returns the path."""
    from slipbench.io import write_text

    rows = trace_rows(tr, run)
    buf = io.StringIO()
    buf.write(",".join(trace_columns(tr)) + "\n")
    for row in rows:
        buf.write(",".join(format_number(float(v)) for v in row) + "\n")
    return write_text(Path(path), buf.getvalue())
