"""Pure functions from closed-loop traces to per-run metrics, and their Monte Carlo summary.

Tracking metrics use the *true* error (reference vs true pose), not the noisy error the
controller saw.  A run that diverged contributes its metrics up to the stop (NaN afterwards is
ignored) and is excluded from the summaries of every metric but the shares of runs
(:data:`RUN_SHARES`); the ``runs`` column of a summary says how many runs it averages.

``ellipsoid_exit_fraction`` uses the P of the certified design the compare ran (the same P for
every controller of a compare, also for the baselines, which have no ellipsoid of their own) and
the *true* error: the guarantee E(P) is invariant is about the state, not about what the noisy
measurement says.  Its per-run value is 1 (left E(P)), 0 (stayed) or NaN (did not start inside:
not counted); its summary is over the runs that started inside, diverged ones included.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.traces import (
    ESTIMATOR_SUM_COLUMNS,
    SUM_COLUMNS,
    MetricSpec,
    RunSums,
    Traces,
    sum_index,
)

__all__ = [
    "ESTIMATOR_METRICS",
    "METRICS",
    "PHYSICS_METRICS",
    "RUN_SHARES",
    "TIMING_METRICS",
    "Summary",
    "estimator_metrics",
    "estimator_sums",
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
    "ellipsoid_exit_fraction": (
        "-",
        "share of the runs starting inside E(P) = {e'Pe <= 1} whose true error later left it "
        "(P of the certified design, the same for every controller; runs starting outside not "
        "counted, n/a if none did; diverged runs counted)",
    ),
    "slip_clip_fraction": ("-", "share of slip estimates clipped into the design box"),
    "slip_error_max": (
        "-",
        "largest |i_est - i| over both wheels and every step: the slip estimate error the "
        "controllers got (after simulation.noise.slip_error_bound and the design-box clip)",
    ),
    "diverged_fraction": ("-", "share of runs stopped because |e| exceeded the limit"),
    "step_time_us": (
        "us",
        "wall time per step per run: the compiled loop, plant included (its compile or cache "
        "load excluded), or the controller calls alone on the numpy loop",
    ),
}

#: Metrics of a physical plant only (:mod:`slipbench.closedloop.plants`: its slip is measured,
#: not given): they follow :data:`METRICS` in a table of such a plant's runs, and are absent on
#: the kinematic plant and for recorded logs.
PHYSICS_METRICS: dict[str, tuple[str, str]] = {
    "slip_outside_range_fraction": (
        "-",
        "share of the measured slips (samples x wheels) outside the design range design.slip: "
        "how often the LPV model's slip box did not hold",
    ),
    "lateral_skid_max": (
        "m/s",
        "largest sideways skid speed of the axle's centre over a sample (the model (3) has none)",
    ),
}

#: Metrics of a slip estimator's runs only (``simulation.estimator: ekf | interval``, or a log
#: with its bound ``i_r_bound, i_l_bound``): the certificate's assumption ``|i - i_hat| <=
#: delta*`` against the estimator's bound ``delta(k)``.  They follow the others in a table of
#: such runs, and are absent for the oracle (its tables are as they were).
ESTIMATOR_METRICS: dict[str, tuple[str, str]] = {
    "slip_bound_within_tolerance_fraction": (
        "-",
        "share of the samples whose slip estimate bound delta(k) is <= delta* on both wheels "
        "(delta*: the slip estimate error the design tolerates, slip_error_tolerated): where the "
        "certificate's assumption held (interval: guaranteed bound; ekf: 3 sigma, not "
        "guaranteed)",
    ),
    "slip_bound_mean": (
        "-",
        "mean over the samples of the slip estimate bound delta(k) (the larger wheel's; void "
        "bounds left out)",
    ),
    "slip_bound_void_fraction": (
        "-",
        "share of the samples without a bound: the interval found its assumptions broken (the "
        "measurements contradicted it; its guarantee is void from then on); 0 for the ekf",
    ),
    "slip_bound_exceeded_fraction": (
        "-",
        "share of the samples with a bound whose slip estimate error |i_est - i| exceeded "
        "delta(k) on some wheel (the bound failed; a true slip outside design.slip makes the "
        "clipped estimate miss it)",
    ),
    "slip_error_rms": (
        "-",
        "RMS of i_est - i over the samples and both wheels: the slip estimate error the "
        "controllers got (after the design-box clip)",
    ),
}

#: Metrics that are wall time: they depend on the machine and its load, not on the closed loop
#: (never regressed, never a margins criterion).
TIMING_METRICS = ("step_time_us",)

#: Metrics that are shares of runs: summarised over every run, diverged or not (a NaN per-run
#: value is a run the share does not count).
RUN_SHARES = ("ellipsoid_exit_fraction", "diverged_fraction")


def _tv(x: NDArray) -> NDArray:
    """Total variation over time (axis 0) summed over the last axis, ignoring NaN; (n,)."""
    return np.nansum(np.abs(np.diff(x, axis=0)), axis=(0, 2))


def trace_sums(traces: Traces, spec: MetricSpec) -> RunSums:
    """The :class:`~slipbench.closedloop.traces.RunSums` of full traces (the reference for the
    kernel's streamed sums); ``spec`` gives P, the state box and v^M."""
    P = np.asarray(spec.P, dtype=float)
    error_max = np.asarray(spec.error_max, dtype=float)
    e = traces.e_true  # (N + 1, n, 3)
    valid = np.isfinite(e).all(axis=-1)  # (N + 1, n)
    count = valid.sum(axis=0)
    # a finite but huge error (a log may hold 1e308) overflows its square: the sums are then
    # inf, a legitimate result that the reports show as n/a, not a warning
    with np.errstate(invalid="ignore", over="ignore"):
        max_abs = np.max(np.where(valid[..., None], np.abs(e), -np.inf), axis=0)
        last = np.take_along_axis(e, (np.maximum(count - 1, 0))[None, :, None], axis=0)[0]
        level = np.einsum("tni,ij,tnj->tn", np.nan_to_num(e), P, np.nan_to_num(e))
        in_e = np.where(valid, level <= 1.0, False)  # (N + 1, n)
        inside = in_e.sum(axis=0)
        # samples up to the stop (the crossing sample is kept; NaN after it is not a sample)
        live = np.arange(e.shape[0])[:, None] <= np.asarray(traces.diverged_at)[None, :]
        started = in_e[0]
        left = started & (live[1:] & ~in_e[1:]).any(axis=0)
        slip_err = np.abs(traces.slip_est - traces.slip)
        slip_err_max = np.max(np.where(np.isnan(slip_err), -np.inf, slip_err), axis=(0, 2))
        violating = np.where(valid, (np.abs(e) > error_max).any(axis=-1), False).sum(axis=0)
        cmd_valid = np.isfinite(traces.cmd).all(axis=-1).sum(axis=0)
        sat = ((traces.cmd < 0.0) | (traces.cmd > spec.max_wheel_speed)).sum(axis=(0, 2))
        sq = np.nansum(e**2, axis=0)
        columns = {
            **{f"sq_e_{c}": sq[:, k] for k, c in enumerate(("x", "y", "theta"))},
            **{f"max_abs_e_{c}": max_abs[:, k] for k, c in enumerate(("x", "y", "theta"))},
            "abs_e_y": np.nansum(np.abs(e[:-1, :, 1]), axis=0),
            "valid": count,
            **{f"last_e_{c}": last[:, k] for k, c in enumerate(("x", "y", "theta"))},
            "inside": inside,
            "violating": violating,
            "cmd_valid": cmd_valid,
            "saturated": sat,
            "wheel_tv": _tv(traces.wheels),
            "virtual_tv": _tv(traces.u),
            "max_abs_slip_error": slip_err_max,
            "started_inside": started,
            "left_ellipsoid": left,
        }
    values = np.column_stack([columns[name] for name in SUM_COLUMNS]).astype(float)
    physics = None
    if traces.lateral_skid is not None:
        skid = traces.lateral_skid
        skid_max = np.max(np.where(np.isnan(skid), -np.inf, skid), axis=0)
        physics = np.column_stack([traces.slip_outside, skid_max]).astype(float)
    estimator = None
    if traces.slip_bound is not None:
        estimator = estimator_sums(traces, spec.slip_tolerance)
    return RunSums(
        values, traces.slip_clipped, traces.diverged_at, traces.steps, physics, estimator
    )


def estimator_sums(traces: Traces, tolerance: float) -> NDArray:
    """The (n, 8) sums of :data:`~slipbench.closedloop.traces.ESTIMATOR_SUM_COLUMNS` of
    traces with a slip bound (``traces.slip_bound``), against delta* = ``tolerance`` [-]."""
    bound = traces.slip_bound  # (N, n, 2); NaN after a stop, inf where void
    present = ~np.isnan(bound).any(axis=-1)  # (N, n)
    void = present & np.isinf(bound).any(axis=-1)
    finite = present & ~void
    err = traces.slip_est - traces.slip
    slips = present & np.isfinite(err).all(axis=-1)
    scored = finite & slips
    with np.errstate(invalid="ignore"):
        wide = np.where(finite, bound.max(axis=-1), 0.0)
        within = finite & (bound <= tolerance).all(axis=-1)
        exceeded = scored & (np.abs(err) > bound).any(axis=-1)
        sq = np.where(slips[..., None], err * err, 0.0).sum(axis=(0, 2))
    columns = {
        "bound_samples": present.sum(axis=0),
        "bound_void": void.sum(axis=0),
        "bound_within": within.sum(axis=0),
        "bound_sum": wide.sum(axis=0),
        "bound_scored": scored.sum(axis=0),
        "bound_exceeded": exceeded.sum(axis=0),
        "slip_samples": slips.sum(axis=0),
        "sq_slip_error": sq,
    }
    return np.column_stack([columns[c] for c in ESTIMATOR_SUM_COLUMNS]).astype(float)


def metrics_from_sums(sums: RunSums, controller_s: float, sample_time: float) -> dict[str, NDArray]:
    """Every metric of :data:`METRICS` for each run from its sums, and those of
    :data:`PHYSICS_METRICS` and :data:`ESTIMATOR_METRICS` when the sums have them; values are
    (n,) arrays.

    ``controller_s`` [s] is the wall time of the controller calls of all runs (``step_time_us``).
    """
    v = {name: sums.values[:, i] for i, name in enumerate(SUM_COLUMNS)}
    count = v["valid"]
    n_cmd = np.maximum(v["cmd_valid"], 1)
    n = sums.runs
    step_us = controller_s / max(sums.steps * n, 1) * 1e6
    at = sum_index("last_e_x")
    last = sums.values[:, at : at + 3]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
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
            "ellipsoid_exit_fraction": np.where(
                v["started_inside"] > 0, v["left_ellipsoid"], np.nan
            ),
            "slip_clip_fraction": sums.clipped / (2 * n_cmd),
            "slip_error_max": v["max_abs_slip_error"],
            "diverged_fraction": (sums.diverged_at <= sums.steps).astype(float),
            "step_time_us": np.full(n, step_us),
        }
        if sums.physics is not None:
            out["slip_outside_range_fraction"] = sums.physics[:, 0] / (2 * n_cmd)
            out["lateral_skid_max"] = sums.physics[:, 1]
        if sums.estimator is not None:
            out.update(estimator_metrics(sums.estimator))
    return out


def estimator_metrics(sums: NDArray) -> dict[str, NDArray]:
    """:data:`ESTIMATOR_METRICS` of each run from its (n, 8) estimator sums (NaN for a run
    without a sample to count)."""
    e = {name: sums[:, i] for i, name in enumerate(ESTIMATOR_SUM_COLUMNS)}
    with np.errstate(invalid="ignore", divide="ignore"):
        samples = e["bound_samples"]
        return {
            "slip_bound_within_tolerance_fraction": e["bound_within"] / samples,
            "slip_bound_mean": e["bound_sum"] / (samples - e["bound_void"]),
            "slip_bound_void_fraction": e["bound_void"] / samples,
            "slip_bound_exceeded_fraction": e["bound_exceeded"] / e["bound_scored"],
            "slip_error_rms": np.sqrt(e["sq_slip_error"] / (2 * e["slip_samples"])),
        }


def per_run_metrics(traces: Traces, spec: MetricSpec) -> dict[str, NDArray]:
    """Every metric of :data:`METRICS` for each run; values are (n,) arrays.

    Uses the sums the simulation streamed (``traces.sums``, every run, also those whose traces
    were not kept) when there are any, else computes them from the traces.

    Parameters
    ----------
    traces : Traces
        From :func:`slipbench.closedloop.simulate.simulate`.
    spec : MetricSpec
        P (``ellipsoid_fraction``), the state box, v^M and T_m.
    """
    sums = traces.sums
    if sums is None:
        sums = trace_sums(traces, spec)
    return metrics_from_sums(sums, traces.controller_s, spec.sample_time)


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
    """Summaries of every metric; diverged runs count only in the shares of runs
    (:data:`RUN_SHARES`), which leave out the runs whose value is NaN (not counted)."""
    finished = ~np.asarray(diverged, dtype=bool)

    def include(name: str, values: NDArray) -> NDArray:
        if name in RUN_SHARES:
            return ~np.isnan(np.asarray(values, dtype=float))
        return finished

    return {name: summarize(values, include(name, values)) for name, values in per_run.items()}
