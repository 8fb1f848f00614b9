"""Result tables: the text files ``compare``, ``sim`` and ``sweep`` write, as strings.

``metrics.csv`` (long form), ``metrics.md`` (the table ``compare`` prints), ``metrics.json``,
``per_run.csv``; ``trace.csv`` for ``sim``.  Every function returns text (or writes one file
atomically through :mod:`slipbench.io`); numbers are formatted locale-free so equal numbers give
equal bytes.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.metrics import METRICS, Summary
from slipbench.closedloop.simulate import Traces
from slipbench.io import write_text

__all__ = [
    "LABEL",
    "TRACE_COLUMNS",
    "cell",
    "metrics_csv",
    "metrics_json",
    "metrics_markdown",
    "per_run_csv",
    "trace_rows",
    "write_trace_csv",
]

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
]

LABEL = (
    "Simulation estimates (not certified): mean over the runs that did not diverge, with the 95 % "
    "t-interval of the mean; same noise per run for every controller."
)


def _num(x: float) -> str:
    """Fixed, locale-free formatting so equal numbers give equal bytes."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "nan"
    return f"{x:.10g}"


def metrics_csv(summaries: Mapping[str, Mapping[str, Summary]]) -> str:
    """``controller,metric,mean,std,ci95_low,ci95_high,runs``; one row per pair."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["controller", "metric", "mean", "std", "ci95_low", "ci95_high", "runs"])
    for ctrl, table in summaries.items():
        for metric in METRICS:
            s = table[metric]
            w.writerow(
                [
                    ctrl,
                    metric,
                    _num(s.mean),
                    _num(s.std),
                    _num(s.ci95_low),
                    _num(s.ci95_high),
                    s.runs,
                ]
            )
    return buf.getvalue()


def cell(s: Summary) -> str:
    """A table cell: ``mean ± CI half-width``, the mean alone for one run, n/a when not
    available."""
    if s.runs == 0:
        return "n/a"
    if math.isnan(s.mean):
        return "—"
    if math.isnan(s.ci95_high):
        return f"{s.mean:.4g}"
    return f"{s.mean:.4g} ± {(s.ci95_high - s.ci95_low) / 2:.2g}"


def metrics_markdown(summaries: Mapping[str, Mapping[str, Summary]], title: str) -> str:
    """A wide table: metrics as rows, controllers as columns, cells ``mean ± CI half-width``."""
    ctrls = list(summaries)
    lines = [f"# {title}", "", LABEL, ""]
    lines.append("| metric [unit] | " + " | ".join(ctrls) + " |")
    lines.append("|---|" + "---|" * len(ctrls))
    for metric, (unit, _) in METRICS.items():
        cells = [cell(summaries[c][metric]) for c in ctrls]
        lines.append(f"| {metric} [{unit}] | " + " | ".join(cells) + " |")
    runs = sorted({summaries[c]["diverged_fraction"].runs for c in ctrls})
    lines.append("")
    lines.append(
        f"Runs per controller: {', '.join(str(r) for r in runs)}. `step_time_us` is a "
        "wall-clock timing (machine-dependent)."
    )
    return "\n".join(lines) + "\n"


def metrics_json(summaries: Mapping[str, Mapping[str, Summary]], meta: Mapping) -> str:
    def clean(x):
        return None if isinstance(x, float) and math.isnan(x) else x

    body = {
        "label": LABEL,
        **meta,
        "units": {k: u for k, (u, _) in METRICS.items()},
        "controllers": {
            c: {m: {k: clean(v) for k, v in vars(s).items()} for m, s in t.items()}
            for c, t in summaries.items()
        },
    }
    return json.dumps(body, indent=2, sort_keys=False) + "\n"


def per_run_csv(per_run: Mapping[str, Mapping[str, NDArray]]) -> str:
    """``controller,run,<metric>...``: every run's metrics (diverged runs included)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["controller", "run", *METRICS])
    for ctrl, table in per_run.items():
        n = len(next(iter(table.values())))
        for i in range(n):
            w.writerow([ctrl, i, *(_num(float(table[m][i])) for m in METRICS)])
    return buf.getvalue()


def trace_rows(tr: Traces, run: int = 0) -> NDArray:
    """The :data:`TRACE_COLUMNS` of one run as an (N + 1, 22) array, one row per sample.

    Row N holds the final pose (t_N, x, y, theta and the reference), so a log scored by
    ``slipbench score`` covers the same N + 1 samples of the true error as ``compare``; its
    other columns (no step is taken from it) are NaN.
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
        ]
    )
    last = np.full((1, steps.shape[1]), np.nan)
    last[0, :7] = [tr.t[N], *tr.pose[N, run], *tr.ref_pose[N]]
    return np.vstack([steps, last])


def write_trace_csv(path: Path, tr: Traces, run: int = 0) -> Path:
    rows = trace_rows(tr, run)
    buf = io.StringIO()
    buf.write(",".join(TRACE_COLUMNS) + "\n")
    for row in rows:
        buf.write(",".join(_num(float(v)) for v in row) + "\n")
    return write_text(path, buf.getvalue())
