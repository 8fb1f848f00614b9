"""Figures of a design-space sweep: the metric over the grid, and the status of every point."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from slipbench.experiments.sweep import Axis, SweepPoint
from slipbench.report.figures import _plt, _save

__all__ = ["plot_sweep"]

_STATUS_COLOURS = {
    "certified": "#2ca02c",
    "refused": "#d62728",
    "infeasible": "#ff7f0e",
    "solver_failed": "#9467bd",
    "uncertified": "#8c564b",
}


_ABBREV = {"refused": "ref", "infeasible": "inf", "solver_failed": "sol", "uncertified": "unc"}


def _numeric(axis: Axis) -> tuple[np.ndarray, list[str]]:
    """Positions and tick labels of an axis (its values if numbers, else indices)."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in axis.values):
        return np.asarray(axis.values, dtype=float), [f"{v:g}" for v in axis.values]
    return np.arange(len(axis.values), dtype=float), [axis.label(v) for v in axis.values]


def _metric_value(r: SweepPoint, metric: str) -> float:
    v = r.value(metric)
    return float(v) if v is not None else np.nan


def plot_sweep(
    out: Path,
    axes: Sequence[Axis],
    points: Sequence[tuple],
    results: Sequence[SweepPoint],
    metric: str = "mu",
) -> list[Path]:
    """``sweep_<metric>.png`` (line or heatmap) and ``frontier.png`` (status per point)."""
    plt = _plt()
    out = Path(out)
    figs = []
    status = [r.status.value for r in results]
    # only certified points have a value worth showing (an uncertified mu is not a bound)
    values = np.array(
        [_metric_value(r, metric) if r.status == "certified" else np.nan for r in results]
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
        ax.set(xlabel=axes[0].key, ylabel=metric, title=f"{metric} over the sweep")
        ax.legend()
    else:
        xa, xt = _numeric(axes[0])
        ya, yt = _numeric(axes[1])
        grid = np.full((len(ya), len(xa)), np.nan)
        stride = int(np.prod([len(a.values) for a in axes[2:]])) if len(axes) > 2 else 1
        for idx in range(0, len(points), stride):  # first value of any further axis
            i, j = divmod(idx // stride, len(ya))
            grid[j, i] = values[idx]
        cmap = plt.get_cmap("viridis").with_extremes(bad="#dddddd")  # uncertified points
        im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap=cmap)
        fig.colorbar(im, ax=ax, label=metric)
        ax.set_xticks(range(len(xa)), xt)
        ax.set_yticks(range(len(ya)), yt)
        for idx in range(0, len(points), stride):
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
            xlabel=axes[0].key,
            ylabel=axes[1].key,
            title=f"{metric}; grey: not certified (ref refused, inf infeasible, "
            "sol solver failed, unc uncertified)",
        )
    figs.append(_save(fig, out / f"sweep_{metric.replace('.', '_')}.png"))

    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    x, xt = _numeric(axes[0])
    if len(axes) >= 2:
        y, yt = _numeric(axes[1])
        pos = [
            (x[i], y[j])
            for i in range(len(x))
            for j in range(len(y))
            for _ in range(int(np.prod([len(a.values) for a in axes[2:]])) or 1)
        ]
        ax.set_yticks(y, yt)
        ax.set_ylabel(axes[1].key)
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
    ax.set_xlabel(axes[0].key)
    ax.set_title("Status of each design point")
    ax.legend(loc="best", fontsize=7)
    figs.append(_save(fig, out / "frontier.png"))
    return figs


def plot_tuning_frontier(
    out: Path,
    labels: Sequence[str],
    results: Sequence[SweepPoint],
    *,
    x: str = "virtual_tv",
    y: str = "rms_e_y",
) -> Path | None:
    """``tuning_frontier.png``: one point per certified design (adaptive, lmi_fixed) in the
    plane smoothness ``x`` / lateral error ``y``, their Pareto front, and the baselines (which do
    not depend on the design) as marked points.  None when the sweep compared no tuned law."""
    from slipbench.closedloop.controllers import registry
    from slipbench.experiments.sweep import TUNED

    certified = [r for r in results if r.status == "certified"]
    tuned = {c: [(r.value(f"{c}.{x}"), r.value(f"{c}.{y}")) for r in certified] for c in TUNED}
    tuned = {c: [p for p in v if None not in p] for c, v in tuned.items()}
    if not any(tuned.values()):
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 5))
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.11, top=0.92)
    for ctrl, pts in tuned.items():
        if not pts:
            continue
        colour = registry.get(ctrl).color
        px, py = np.array(pts).T
        ax.scatter(px, py, s=18, color=colour, alpha=0.6, label=f"{ctrl} ({len(pts)} designs)")
        order = np.argsort(px)
        front = np.minimum.accumulate(py[order])
        ax.step(px[order], front, where="post", color=colour, lw=1.2)
    names = sorted({c for r in certified for c in r.metrics} - set(TUNED))
    for name in names:
        vals = [(r.value(f"{name}.{x}"), r.value(f"{name}.{y}")) for r in certified]
        vals = [v for v in vals if None not in v]
        if vals:
            bx, by = np.median(np.array(vals), axis=0)
            colour = registry.get(name).color
            ax.scatter([bx], [by], marker="*", s=180, color=colour, edgecolor="black", label=name)
    ax.set(
        xscale="log",
        xlabel=f"{x} (smoothness; lower is smoother)",
        ylabel=f"{y} [m]",
        title="Tuning frontier: certified designs (dots, Pareto front) vs baselines (stars)",
    )
    ax.legend(fontsize=7, loc="best")
    return _save(fig, Path(out) / "tuning_frontier.png")
