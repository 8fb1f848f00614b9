"""Pure functions from closed-loop traces to per-run metrics, and their Monte Carlo summary.

Tracking metrics use the *true* error (reference vs true pose), not the noisy error the
controller saw.  A run that diverged contributes its metrics up to the stop (NaN afterwards is
ignored) and is excluded from the summaries of every metric but ``diverged_fraction``; the
``runs`` column of a summary says how many runs it averages.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.simulate import Traces

__all__ = [
    "METRICS",
    "SUM_COLUMNS",
    "RunSums",
    "Summary",
    "metrics_from_sums",
    "per_run_metrics",
    "summarize",
    "summarize_runs",
    "trace_sums",
]

#: Metric name -> (unit, description).  The order is the order of every table.
METRICS: dict[str, tuple[str, str]] = {
    "rms_e_x": ("m", "RMS longitudinal error"),
    "rms_e_y": ("m", "RMS lateral error"),
    "rms_e_theta": ("rad", "RMS heading error"),
    "max_abs_e_x": ("m", "largest |e_x|"),
    "max_abs_e_y": ("m", "largest |e_y|"),
    "max_abs_e_theta": ("rad", "largest |e_theta|"),
    "iae_e_y": ("m s", "integral of |e_y| dt"),
    "final_error_norm": ("-", "|e| at the end, e = [e_x, e_y, e_theta] (m and rad mixed)"),
    "wheel_tv": ("m/s", "total variation of the applied wheel speeds, both wheels"),
    "virtual_tv": ("-", "total variation of u_1 [m/s] plus u_2 [rad/s]"),
    "saturation_fraction": ("-", "share of wheel commands outside [0, v^M]"),
    "state_violation_fraction": ("-", "share of samples with some |e_i| > error_max_i"),
    "ellipsoid_fraction": ("-", "share of samples with e'Pe <= 1 (inside the invariant set)"),
    "slip_clip_fraction": ("-", "share of slip estimates clipped into the design box"),
    "diverged_fraction": ("-", "share of runs stopped because |e| exceeded the limit"),
    "step_time_us": ("us", "controller wall time per step per run"),
}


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
)


@dataclass(frozen=True, eq=False)
class RunSums:
    """What a closed loop accumulates per run, for :func:`metrics_from_sums`.

    Attributes
    ----------
    values : (n, len(SUM_COLUMNS)) array
        The sums of :data:`SUM_COLUMNS`.
    clipped : (n,) int array
        Slip estimates clipped into the design box.
    diverged_at : (n,) int array
        The sample that left the divergence limit, N + 1 for runs that finished.
    steps : int
        N.
    """

    values: NDArray
    clipped: NDArray
    diverged_at: NDArray
    steps: int

    @property
    def runs(self) -> int:
        return int(self.values.shape[0])


def _tv(x: NDArray) -> NDArray:
    """Total variation over time (axis 0) summed over the last axis, ignoring NaN; (n,)."""
    return np.nansum(np.abs(np.diff(x, axis=0)), axis=(0, 2))


def trace_sums(traces: Traces, P: NDArray, error_max: NDArray, max_wheel_speed: float) -> RunSums:
    """The :class:`RunSums` of full traces (the reference for the kernel's streamed sums)."""
    e = traces.e_true  # (N + 1, n, 3)
    valid = np.isfinite(e).all(axis=-1)  # (N + 1, n)
    count = valid.sum(axis=0)
    with np.errstate(invalid="ignore"):
        max_abs = np.max(np.where(valid[..., None], np.abs(e), -np.inf), axis=0)
        last = np.take_along_axis(e, (np.maximum(count - 1, 0))[None, :, None], axis=0)[0]
        level = np.einsum("tni,ij,tnj->tn", np.nan_to_num(e), P, np.nan_to_num(e))
        inside = np.where(valid, level <= 1.0, False).sum(axis=0)
        violating = np.where(valid, (np.abs(e) > error_max).any(axis=-1), False).sum(axis=0)
        cmd_valid = np.isfinite(traces.cmd).all(axis=-1).sum(axis=0)
        sat = ((traces.cmd < 0.0) | (traces.cmd > max_wheel_speed)).sum(axis=(0, 2))
    values = np.column_stack(
        [
            np.nansum(e**2, axis=0),
            max_abs,
            np.nansum(np.abs(e[:-1, :, 1]), axis=0),
            count,
            last,
            inside,
            violating,
            cmd_valid,
            sat,
            _tv(traces.wheels),
            _tv(traces.u),
        ]
    ).astype(float)
    return RunSums(values, traces.slip_clipped, traces.diverged_at, traces.steps)


def metrics_from_sums(sums: RunSums, controller_s: float, sample_time: float) -> dict[str, NDArray]:
    """Every metric of :data:`METRICS` for each run from its sums; values are (n,) arrays.

    ``controller_s`` [s] is the wall time of the controller calls of all runs (``step_time_us``).
    """
    v = {name: sums.values[:, i] for i, name in enumerate(SUM_COLUMNS)}
    count = v["valid"]
    n_cmd = np.maximum(v["cmd_valid"], 1)
    n = sums.runs
    step_us = controller_s / max(sums.steps * n, 1) * 1e6
    last = sums.values[:, 8:11]
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = {c: np.sqrt(v[f"sq_e_{c}"] / count) for c in ("x", "y", "theta")}
        out = {
            "rms_e_x": rms["x"],
            "rms_e_y": rms["y"],
            "rms_e_theta": rms["theta"],
            "max_abs_e_x": v["max_abs_e_x"],
            "max_abs_e_y": v["max_abs_e_y"],
            "max_abs_e_theta": v["max_abs_e_theta"],
            "iae_e_y": v["abs_e_y"] * sample_time,
            "final_error_norm": np.linalg.norm(last, axis=-1),
            "wheel_tv": v["wheel_tv"],
            "virtual_tv": v["virtual_tv"],
            "saturation_fraction": v["saturated"] / (2 * n_cmd),
            "state_violation_fraction": v["violating"] / count,
            "ellipsoid_fraction": v["inside"] / count,
            "slip_clip_fraction": sums.clipped / (2 * n_cmd),
            "diverged_fraction": (sums.diverged_at <= sums.steps).astype(float),
            "step_time_us": np.full(n, step_us),
        }
    return out


def per_run_metrics(
    traces: Traces,
    P: NDArray,
    error_max: NDArray,
    max_wheel_speed: float,
    sample_time: float,
) -> dict[str, NDArray]:
    """Every metric of :data:`METRICS` for each run; values are (n,) arrays.

    Uses the sums the simulation streamed (``traces.sums``, every run, also those whose traces
    were not kept) when there are any, else computes them from the traces.

    Parameters
    ----------
    traces : Traces
        From :func:`slipbench.closedloop.simulate.simulate`.
    P : (3, 3) array
        The ellipsoid matrix of the design (for ``ellipsoid_fraction``).
    error_max : (3,) array
        State box [m, m, rad].
    max_wheel_speed : float
        v^M [m/s].
    sample_time : float
        T_m [s].
    """
    sums = traces.sums
    if sums is None:
        sums = trace_sums(traces, P, np.asarray(error_max), max_wheel_speed)
    return metrics_from_sums(sums, traces.controller_s, sample_time)


@dataclass(frozen=True)
class Summary:
    """Mean, sample standard deviation and 95 % t-interval of the mean over ``runs`` runs."""

    mean: float
    std: float
    ci95_low: float
    ci95_high: float
    runs: int


def summarize(values: NDArray, include: NDArray | None = None) -> Summary:
    """Summarise per-run values (the runs where ``include`` is True; all by default).

    With one run the standard deviation and the interval are NaN.
    """
    x = np.asarray(values, dtype=float)
    if include is not None:
        x = x[np.asarray(include, dtype=bool)]
    n = int(x.size)
    if n == 0:
        nan = float("nan")
        return Summary(nan, nan, nan, nan, 0)
    mean = float(x.mean())
    if n == 1:
        nan = float("nan")
        return Summary(mean, nan, nan, nan, 1)
    from scipy.special import stdtrit  # the t quantile; scipy.stats would cost ~0.5 s more

    std = float(x.std(ddof=1))
    half = float(stdtrit(n - 1, 0.975)) * std / np.sqrt(n)
    return Summary(mean, std, mean - half, mean + half, n)


def summarize_runs(per_run: dict[str, NDArray], diverged: NDArray) -> dict[str, Summary]:
    """Summaries of every metric; diverged runs count only in ``diverged_fraction``."""
    finished = ~np.asarray(diverged, dtype=bool)
    return {
        name: summarize(values, None if name == "diverged_fraction" else finished)
        for name, values in per_run.items()
    }
