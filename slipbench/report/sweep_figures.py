"""Figures of a design-space sweep: the metric over the grid, and the status of every point.

The figures take plain data, not the sweep's types: an axis is a tuple ``(key, values, labels)``
(the dotted key, its values in grid order, and their tick labels, used when the values are not
numbers), and a point is a mapping of sweep.csv's columns (``status`` as text, ``mu``, a
certificate or timing column, ``controller.metric``; a missing or None value is not available),
one per grid point, first axis slowest (``SweepPoint.row()`` makes one).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from slipbench.report.figures import pyplot, save_png
from slipbench.report.styles import style

__all__ = ["plot_sweep", "plot_tuning_frontier"]

PlainAxis = tuple[str, Sequence[Any], Sequence[str]]
Row = Mapping[str, Any]

_STATUS_COLOURS = {
    "certified": "#2ca02c",
    "refused": "#d62728",
    "infeasible": "#ff7f0e",
    "solver_failed": "#9467bd",
    "uncertified": "#8c564b",
}


_ABBREV = {"refused": "ref", "infeasible": "inf", "solver_failed": "sol", "uncertified": "unc"}


def _key(axis: PlainAxis) -> str:
    return axis[0]


def _size(axis: PlainAxis) -> int:
    return len(axis[1])


def _numeric(axis: PlainAxis) -> tuple[np.ndarray, list[str]]:
    """Positions and tick labels of an axis (its values if numbers, else indices)."""
    _, values, labels = axis
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float), [f"{v:g}" for v in values]
    return np.arange(len(values), dtype=float), list(labels)


def _value(row: Row, column: str) -> float | None:
    v = row.get(column)
    return None if v is None else float(v)


def _metric_value(row: Row, metric: str) -> float:
    v = _value(row, metric)
    return v if v is not None else np.nan


def plot_sweep(
    out: Path,
    axes: Sequence[PlainAxis],
    rows: Sequence[Row],
    metric: str = "mu",
) -> list[Path]:
    """``sweep_<metric>.png`` (line or heatmap) and ``frontier.png`` (status per point).

    Parameters
    ----------
    out : path
        Directory of the PNG files.
    axes : sequence of (key, values, labels)
        The grid's axes (see the module's docstring).
    rows : sequence of mapping
        One per grid point, first axis slowest.
    metric : str
        The column the first figure shows (certified points only).
    """
    plt = pyplot()
    out = Path(out)
    figs = []
    status = [str(r["status"]) for r in rows]
    # only certified points have a value worth showing (an uncertified mu is not a bound)
    values = np.array(
        [_metric_value(r, metric) if r["status"] == "certified" else np.nan for r in rows]
    )
    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    if len(axes) == 1:
        x, ticks = _numeric(axes[0])
        ok = np.array([s == "certified" for s in status])
        ax.plot(x[ok], values[ok], "o-", color="#1f77b4", label=f"{metric} (certified)")
        for st_name, colour in _STATUS_COLOURS.items():
            sel = np.array([s == st_name for s in status]) & ~ok
            if sel.any():
                base = np.nanmin(values) if np.isfinite(values).any() else 0.0
                ax.plot(
                    x[sel], np.full(sel.sum(), base), "x", color=colour, ms=10, mew=2, label=st_name
                )
        ax.set_xticks(x, ticks)
        ax.set(xlabel=_key(axes[0]), ylabel=metric, title=f"{metric} over the sweep")
        ax.legend()
    else:
        xa, xt = _numeric(axes[0])
        ya, yt = _numeric(axes[1])
        grid = np.full((len(ya), len(xa)), np.nan)
        stride = int(np.prod([_size(a) for a in axes[2:]])) if len(axes) > 2 else 1
        for idx in range(0, len(rows), stride):  # first value of any further axis
            i, j = divmod(idx // stride, len(ya))
            grid[j, i] = values[idx]
        cmap = plt.get_cmap("viridis").with_extremes(bad="#dddddd")  # uncertified points
        im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap=cmap)
        fig.colorbar(im, ax=ax, label=metric)
        ax.set_xticks(range(len(xa)), xt)
        ax.set_yticks(range(len(ya)), yt)
        for idx in range(0, len(rows), stride):
            i, j = divmod(idx // stride, len(ya))
            if status[idx] != "certified":
                ax.text(
                    i,
                    j,
                    _ABBREV.get(status[idx], status[idx]),
                    ha="center",
                    va="center",
                    color=_STATUS_COLOURS.get(status[idx], "black"),
                    fontsize=7,
                    fontweight="bold",
                )
        ax.set(
            xlabel=_key(axes[0]),
            ylabel=_key(axes[1]),
            title=f"{metric}; grey: not certified (ref refused, inf infeasible, "
            "sol solver failed, unc uncertified)",
        )
    figs.append(save_png(fig, out / f"sweep_{metric.replace('.', '_')}.png"))

    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    x, xt = _numeric(axes[0])
    if len(axes) >= 2:
        y, yt = _numeric(axes[1])
        pos = [
            (x[i], y[j])
            for i in range(len(x))
            for j in range(len(y))
            for _ in range(int(np.prod([_size(a) for a in axes[2:]])) or 1)
        ]
        ax.set_yticks(y, yt)
        ax.set_ylabel(_key(axes[1]))
    else:
        pos = [(xi, 0.0) for xi in x]
        ax.set_yticks([])
    for st_name, colour in _STATUS_COLOURS.items():
        pts = [p for p, s in zip(pos, status, strict=True) if s == st_name]
        if pts:
            px, py = zip(*pts, strict=True)
            ax.scatter(px, py, s=120, color=colour, label=st_name, edgecolor="black")
    if len(axes) == 1:  # the frontier: between the last certified and the first other point
        cert = [xi for xi, s in zip(x, status, strict=True) if s == "certified"]
        other = [xi for xi, s in zip(x, status, strict=True) if s != "certified"]
        if cert and other and max(cert) < min(other):
            ax.axvline(
                0.5 * (max(cert) + min(other)), color="black", ls="--", label="feasibility frontier"
            )
    ax.set_xticks(x, xt)
    ax.set_xlabel(_key(axes[0]))
    ax.set_title("Status of each design point")
    ax.legend(loc="best", fontsize=7)
    figs.append(save_png(fig, out / "frontier.png"))
    return figs


def plot_tuning_frontier(
    out: Path,
    rows: Sequence[Row],
    *,
    tuned: Sequence[str],
    x: str = "virtual_tv",
    y: str = "rms_e_y",
) -> Path | None:
    """``tuning_frontier.png``: one point per certified design of each ``tuned`` controller
    (e.g. adaptive, lmi_fixed) in the plane smoothness ``x`` / lateral error ``y``, their Pareto
    front, and the other controllers (baselines, which do not depend on the design) as marked
    points at their median.  None when no certified row has a tuned controller's ``x`` and
    ``y``.  ``rows`` as for :func:`plot_sweep`."""
    certified = [r for r in rows if r["status"] == "certified"]
    pairs = {c: [(_value(r, f"{c}.{x}"), _value(r, f"{c}.{y}")) for r in certified] for c in tuned}
    pairs = {c: [p for p in v if None not in p] for c, v in pairs.items()}
    if not any(pairs.values()):
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 5))
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.11, top=0.92)
    for ctrl, pts in pairs.items():
        if not pts:
            continue
        colour = style(ctrl).color
        px, py = np.array(pts).T
        ax.scatter(px, py, s=18, color=colour, alpha=0.6, label=f"{ctrl} ({len(pts)} designs)")
        order = np.argsort(px)
        front = np.minimum.accumulate(py[order])
        ax.step(px[order], front, where="post", color=colour, lw=1.2)
    names = sorted({k[: -len(x) - 1] for r in certified for k in r if k.endswith(f".{x}")})
    for name in (n for n in names if n not in tuned):
        vals = [(_value(r, f"{name}.{x}"), _value(r, f"{name}.{y}")) for r in certified]
        vals = [v for v in vals if None not in v]
        if vals:
            bx, by = np.median(np.array(vals), axis=0)
            colour = style(name).color
            ax.scatter([bx], [by], marker="*", s=180, color=colour, edgecolor="black", label=name)
    ax.set(
        xscale="log",
        xlabel=f"{x} (smoothness; lower is smoother)",
        ylabel=f"{y} [m]",
        title="Tuning frontier: certified designs (dots, Pareto front) vs baselines (stars)",
    )
    ax.legend(fontsize=7, loc="best")
    return save_png(fig, Path(out) / "tuning_frontier.png")
