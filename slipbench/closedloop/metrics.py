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

__all__ = ["METRICS", "Summary", "per_run_metrics", "summarize", "summarize_runs"]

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


def _tv(x: NDArray) -> NDArray:
    """Total variation over time (axis 0) summed over the last axis, ignoring NaN; (n,)."""
    return np.nansum(np.abs(np.diff(x, axis=0)), axis=(0, 2))


def per_run_metrics(
    traces: Traces,
    P: NDArray,
    error_max: NDArray,
    max_wheel_speed: float,
    sample_time: float,
) -> dict[str, NDArray]:
    """Every metric of :data:`METRICS` for each run; values are (n,) arrays.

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
    e = traces.e_true  # (N + 1, n, 3)
    valid = np.isfinite(e).all(axis=-1)  # (N + 1, n)
    count = valid.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(np.nansum(e**2, axis=0) / count[:, None])
        max_abs = np.nanmax(np.where(valid[..., None], np.abs(e), -np.inf), axis=0)
        last = np.take_along_axis(e, (np.maximum(count - 1, 0))[None, :, None], axis=0)[0]
        level = np.einsum("tni,ij,tnj->tn", np.nan_to_num(e), P, np.nan_to_num(e))
        inside = np.where(valid, level <= 1.0, False).sum(axis=0) / count
        violation = np.where(valid, (np.abs(e) > error_max).any(axis=-1), False).sum(axis=0)
        cmd_valid = np.isfinite(traces.cmd).all(axis=-1)  # (N, n)
        n_cmd = np.maximum(cmd_valid.sum(axis=0), 1)
        sat = ((traces.cmd < 0.0) | (traces.cmd > max_wheel_speed)).sum(axis=(0, 2))
    n = traces.runs
    step_us = traces.controller_s / max(traces.steps * n, 1) * 1e6
    return {
        "rms_e_x": rms[:, 0],
        "rms_e_y": rms[:, 1],
        "rms_e_theta": rms[:, 2],
        "max_abs_e_x": max_abs[:, 0],
        "max_abs_e_y": max_abs[:, 1],
        "max_abs_e_theta": max_abs[:, 2],
        "iae_e_y": np.nansum(np.abs(e[:-1, :, 1]), axis=0) * sample_time,
        "final_error_norm": np.linalg.norm(last, axis=-1),
        "wheel_tv": _tv(traces.wheels),
        "virtual_tv": _tv(traces.u),
        "saturation_fraction": sat / (2 * n_cmd),
        "state_violation_fraction": violation / count,
        "ellipsoid_fraction": inside,
        "slip_clip_fraction": traces.slip_clipped / (2 * n_cmd),
        "diverged_fraction": traces.diverged.astype(float),
        "step_time_us": np.full(n, step_us),
    }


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
