"""Running a sweep: the executor (serial or Dask), the per-point cache, and the figures.

The executor is Dask distributed: by default a ``LocalCluster`` of one single-threaded worker
process per core, or an existing scheduler given by address, so the same code path runs on a
laptop and on a cluster.  ``scheduler="none"`` evaluates the points in this process, in order.
Each point's result is cached as ``<cache>/<key>.json`` (see :func:`~.sweep.cache_key`)
as soon as it arrives, so an interrupted or extended sweep computes only new points.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from slipbench.config.schema import Config
from slipbench.experiments.sweep import Axis, cache_key, evaluate_point
from slipbench.io import write_text

__all__ = ["plot_sweep", "run_sweep"]


def _read_cached(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None  # unreadable: recompute (and overwrite)
    return data if isinstance(data, dict) and "status" in data else None


def run_sweep(
    configs: Sequence[Config],
    compare: dict | None,
    *,
    cache: Path,
    force: bool = False,
    scheduler: str | None = None,
    workers: int | None = None,
    on_result: Callable[[int, dict, str], None] | None = None,
) -> list[dict]:
    """Evaluate every point (from the cache where possible); results in point order.

    Parameters
    ----------
    configs
        The grid points (validated configs).
    compare
        ``{"runs", "seed", "controllers"}`` or None.
    cache
        Directory of cached point results.
    force
        Recompute every point.
    scheduler
        ``None``: a new LocalCluster; ``"none"``: serial in this process; else a scheduler
        address such as ``tcp://host:8786``.
    workers
        Size of the LocalCluster (default: one per core).
    on_result
        Called as ``on_result(index, result, source)`` with source ``cached``, ``computed`` or
        ``failed``.
    """
    cache = Path(cache)
    keys = [cache_key(c, compare) for c in configs]
    results: list[dict | None] = [None] * len(configs)
    todo = []
    for i, key in enumerate(keys):
        hit = None if force else _read_cached(cache / f"{key}.json")
        if hit is not None:
            results[i] = {**hit, "cached": True}
            if on_result:
                on_result(i, results[i], "cached")
        else:
            todo.append(i)

    def done(i: int, res: dict) -> None:
        write_text(cache / f"{keys[i]}.json", json.dumps(res, sort_keys=True) + "\n")
        results[i] = {**res, "cached": False}
        if on_result:
            on_result(i, results[i], "computed" if res["status"] == "certified" else "failed")

    payloads = {i: configs[i].model_dump(mode="json") for i in todo}
    if todo and scheduler == "none":
        for i in todo:
            done(i, evaluate_point(payloads[i], compare))
    elif todo:
        _run_dask(todo, payloads, compare, scheduler, workers, done)
    return [r for r in results if r is not None]


def _run_dask(todo, payloads, compare, scheduler, workers, done) -> None:
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            host="127.0.0.1",
        )
        client = Client(cluster)
    else:
        client = Client(scheduler, timeout="20s")
    try:
        futures = {client.submit(evaluate_point, payloads[i], compare, pure=False): i for i in todo}
        for fut in as_completed(futures):
            done(futures[fut], fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ----------------------------------------------------------------------------- figures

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


def _metric_value(r: dict, metric: str) -> float:
    if metric in r:
        v = r[metric]
    elif "." in metric:
        ctrl, name = metric.split(".", 1)
        v = r.get("metrics", {}).get(ctrl, {}).get(name)
    else:
        v = None
    return float(v) if v is not None else np.nan


def plot_sweep(
    out: Path,
    axes: Sequence[Axis],
    points: Sequence[tuple],
    results: Sequence[dict],
    metric: str = "mu",
) -> list[Path]:
    """``sweep_<metric>.png`` (line or heatmap) and ``frontier.png`` (status per point)."""
    from slipbench.report.figures import _plt, _save

    plt = _plt()
    out = Path(out)
    figs = []
    status = [r["status"] for r in results]
    # only certified points have a value worth showing (an uncertified mu is not a bound)
    values = np.array(
        [_metric_value(r, metric) if r["status"] == "certified" else np.nan for r in results]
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
