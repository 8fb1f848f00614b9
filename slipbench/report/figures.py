"""Figures (PNG, one style) after the paper's: XY paths (Fig. 4a), slip (4b), errors (5), wheel
speeds and virtual inputs (6), and 2-D cuts of the invariant ellipsoid with Psi and the state box
(3).  Monte Carlo figures show the median over runs with a 5-95 % band.  Colours and line styles
come from :mod:`slipbench.report.styles`.

Each figure is one function of plain data that writes one file, so :class:`FigurePool` can draw
them in worker processes, in parallel: the same files (the same calls, in another process).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.bands import Bands
from slipbench.closedloop.traces import Traces, first_runs
from slipbench.io import atomic_path
from slipbench.report import styles

__all__ = [
    "FigurePool",
    "figure_jobs",
    "figure_pool",
    "plot_all",
    "plot_ellipsoid",
    "plot_errors",
    "plot_inputs",
    "plot_slip",
    "plot_xy",
    "pyplot",
    "save_png",
]

# ---------------------------------------------------------------------------- figures

_REFERENCE = "black"


def _style(name: str) -> dict:
    """Colour and line style of a controller (:func:`slipbench.report.styles.style`)."""
    return styles.style(name).kwargs()


def pyplot():
    """matplotlib.pyplot on the Agg backend, in the house style (every figure of slipbench)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(
        {
            "figure.dpi": 110,
            "savefig.dpi": 110,
            "font.size": 9,
            "axes.grid": True,
            "grid.alpha": 0.3,
            "legend.fontsize": 8,
            "axes.titlesize": 10,
            "lines.linewidth": 1.2,
            # titles at the top of the axes, where matplotlib's automatic placement puts them
            # (no figure here has tick labels on top): the same pixels, without its search
            # through every tick label's extent (~20 % of the drawing of a 4-axes figure)
            "axes.titley": 1.0,
        }
    )
    return plt


def _band(ax, bands: Bands, signal: str, name: str) -> None:
    """Median over runs with the 5-95 % band (precomputed)."""
    style = _style(name)
    t, med = bands.t[signal], bands.med[signal]
    if bands.runs > 1:
        ax.fill_between(
            t, bands.lo[signal], bands.hi[signal], color=style["color"], alpha=0.2, lw=0
        )
    ax.plot(t, med, label=name, **style)


#: Space kept between the figure legend and the lowest axis label [fraction of the figure].
LEGEND_PAD = 0.01


def _figure_legend(fig, ax, ncol: int = 6):
    """``ax``'s entries as one legend at the bottom of ``fig``, below every axis and its
    labels: the bottom margin grows by what the legend's rows (as many as the entries need)
    would cover (with seven controllers in three columns they covered the x label)."""
    handles, labels = ax.get_legend_handles_labels()
    legend = fig.legend(
        handles, labels, loc="lower center", ncol=ncol, bbox_to_anchor=(0.5, 0.0), frameon=False
    )
    renderer = fig.canvas.get_renderer()
    to_fig = fig.transFigure.inverted()
    top = legend.get_window_extent(renderer).transformed(to_fig).y1
    lowest = min(a.get_tightbbox(renderer).transformed(to_fig).y0 for a in fig.axes)
    if lowest < top + LEGEND_PAD:
        fig.subplots_adjust(bottom=fig.subplotpars.bottom + top + LEGEND_PAD - lowest)
    return legend


def save_png(fig, path: Path) -> Path:
    """Write ``fig`` to ``path`` as PNG, atomically, and close it; returns ``path``."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", pil_kwargs={"compress_level": 1})
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def plot_xy(all_traces: Mapping[str, Traces], path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 5))
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.1, top=0.93)
    ref = next(iter(all_traces.values())).ref_pose
    ax.plot(ref[:, 0], ref[:, 1], "--", color=_REFERENCE, label="reference", lw=1.6)
    for name, tr in all_traces.items():
        ax.plot(tr.pose[:, 0, 0], tr.pose[:, 0, 1], label=name, **_style(name))
    ax.set(xlabel="x [m]", ylabel="y [m]", title="Paths (run 0) — cf. Fig. 4a")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    return save_png(fig, path)


def plot_slip(tr: Traces, slip_bounds, path: Path) -> Path:
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.11, top=0.93, hspace=0.3)
    t = tr.t[: tr.steps]
    for w, (ax, side) in enumerate(zip(axes, ("right", "left"), strict=True)):
        ax.plot(t, tr.slip_est[:, 0, w], color="#999999", lw=0.8, label="estimate (run 0)")
        ax.plot(t, tr.slip[:, 0, w], color="black", label="true")
        for bound in slip_bounds:
            ax.axhline(bound, color="grey", ls=":", lw=1)
        ax.set_ylabel(f"i_{side[0]} [-]")
        ax.set_title(f"{side} wheel slip" + (" — cf. Fig. 4b" if w == 0 else ""))
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("t [s]")
    return save_png(fig, path)


def _over(bands: Bands) -> str:
    if bands.method == "exact":
        return f"{bands.runs} runs"
    return f"{bands.runs} runs (binned)"


def plot_errors(all_bands: Mapping[str, Bands], path: Path) -> Path:
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    fig.subplots_adjust(left=0.12, right=0.98, bottom=0.11, top=0.95, hspace=0.12)
    labels = ("e_x [m]", "e_y [m]", "e_θ [rad]")
    for name, bands in all_bands.items():
        for signal, ax in zip(("e_x", "e_y", "e_theta"), axes, strict=True):
            _band(ax, bands, signal, name)
    for ax, lab in zip(axes, labels, strict=True):
        ax.set_ylabel(lab)
    over = _over(next(iter(all_bands.values())))
    axes[0].set_title(f"True tracking error, median and 5–95 % over {over} — cf. Fig. 5")
    axes[-1].set_xlabel("t [s]")
    _figure_legend(fig, axes[0], ncol=3)
    return save_png(fig, path)


def plot_inputs(
    first: Traces, all_bands: Mapping[str, Bands], max_wheel_speed: float, path: Path
) -> Path:
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.14, top=0.94, hspace=0.12, wspace=0.2)
    t = first.t[: first.steps]
    cells = zip(("wheel_r", "wheel_l", "u_1", "u_2"), axes.T.flat, strict=True)
    for signal, ax in cells:
        for name, bands in all_bands.items():
            _band(ax, bands, signal, name)
    for w, ax in enumerate(axes[:, 0]):
        ax.plot(t, first.ref_wheels[:, w], "--", color="black", lw=1, label="reference")
        ax.axhline(max_wheel_speed, color="grey", ls=":", lw=1, label="v^M")
    axes[0, 0].set(ylabel="v_r applied [m/s]", title="Wheel speeds — cf. Fig. 6a")
    axes[1, 0].set(ylabel="v_l applied [m/s]", xlabel="t [s]")
    axes[0, 1].set(ylabel="u_1 [m/s]", title="Virtual inputs (8)(9) — cf. Fig. 6b")
    axes[1, 1].set(ylabel="u_2 [rad/s]", xlabel="t [s]")
    _figure_legend(fig, axes[0, 0], ncol=7)
    return save_png(fig, path)


def _ellipse_cut(P: NDArray, i: int, j: int, n: int = 400) -> NDArray:
    """Boundary of {e : e'Pe <= 1, e_k = 0 for k not in (i, j)} in the (i, j) plane."""
    M = P[np.ix_([i, j], [i, j])]
    w, V = np.linalg.eigh(M)
    s = np.linspace(0, 2 * np.pi, n)
    circle = np.stack([np.cos(s), np.sin(s)])
    return (V @ (circle / np.sqrt(w)[:, None])).T


def plot_ellipsoid(P, error_max, performance_box, path: Path, traces: Traces | None = None):
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.6))
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.25, top=0.9, wspace=0.3)
    names = ("e_x [m]", "e_y [m]", "e_θ [rad]")
    for ax, (i, j) in zip(axes, ((0, 1), (0, 2), (1, 2)), strict=True):
        cut = _ellipse_cut(np.asarray(P), i, j)
        ax.plot(cut[:, 0], cut[:, 1], color="#1f77b4", label="ε(P) cut (other coord. = 0)")
        for box, style, lab in (
            (error_max, "-", "state box (37)"),
            (performance_box, "--", "Ψ (39)"),
        ):
            a, b = box[i], box[j]
            ax.plot([-a, a, a, -a, -a], [-b, -b, b, b, -b], style, color="black", lw=1, label=lab)
        if traces is not None:
            e = traces.e_true[:, 0]
            ax.plot(
                e[:, i],
                e[:, j],
                color="#9467bd",
                lw=0.8,
                alpha=0.8,
                label=f"{traces.controller} error (run 0)",
            )
        ax.set(xlabel=names[i], ylabel=names[j])
        ax.set_aspect("equal", adjustable="datalim")
    fig.suptitle("Invariant ellipsoid ε(P) (2-D cuts), Ψ and the state box — cf. Fig. 3")
    _figure_legend(fig, axes[0], ncol=4)
    return save_png(fig, path)


#: A figure to draw: a function of this module and its arguments (it writes one PNG and
#: returns its path).
Job = tuple[Callable[..., Path], tuple]


def figure_jobs(
    out: Path,
    all_traces: Mapping[str, Traces],
    all_bands: Mapping[str, Bands],
    *,
    P: NDArray,
    error_max,
    performance_box,
    slip_bounds,
    max_wheel_speed: float,
) -> list[Job]:
    """The figures of a compare as jobs, in the order :func:`plot_all` returns their paths.

    They need run 0 of the traces only, so the traces are cut to it (what a worker process is
    sent stays small whatever the runs kept).  The ellipsoid figure shows the run of the law the
    certificate covers (the registry's ``certified="scheduled"``), else the first controller's.
    """
    from slipbench.closedloop.controllers import registry

    out = Path(out)
    run0 = {name: tr if tr.runs == 1 else first_runs(tr, 1) for name, tr in all_traces.items()}
    first = next(iter(run0.values()))
    scheduled = [c for c in registry.names(certified="scheduled") if c in run0]
    shown = run0[scheduled[0]] if scheduled else first  # the run P's ellipsoid is about
    return [
        (plot_xy, (run0, out / "xy.png")),
        (plot_slip, (first, slip_bounds, out / "slip.png")),
        (plot_errors, (all_bands, out / "errors.png")),
        (plot_inputs, (first, all_bands, max_wheel_speed, out / "inputs.png")),
        (plot_ellipsoid, (P, error_max, performance_box, out / "ellipsoid.png", shown)),
    ]


def plot_all(
    out: Path,
    all_traces: Mapping[str, Traces],
    all_bands: Mapping[str, Bands],
    *,
    pool: FigurePool | None = None,
    **design: Any,
) -> list[Path]:
    """Write every figure into ``out`` (in ``pool``'s processes if given); returns their
    paths.  ``design`` holds the keywords of :func:`figure_jobs` (``P``, ``error_max``,
    ``performance_box``, ``slip_bounds``, ``max_wheel_speed``)."""
    jobs = figure_jobs(out, all_traces, all_bands, **design)
    if pool is None:
        return [fn(*args) for fn, args in jobs]
    return pool.draw(jobs)()


# ---------------------------------------------------------------------------- in parallel

#: Worker processes of a :class:`FigurePool` (at most; never more than the cores).
POOL_PROCESSES = 2


def _single_threaded() -> bool:
    """True when this process has one thread (Linux: ``/proc/self/task``), so a fork copies
    no lock another thread holds (numba's, OpenBLAS's and a progress bar's threads included)."""
    try:
        return len(os.listdir("/proc/self/task")) == 1
    except OSError:  # pragma: no cover - not Linux
        return False


def _worker_start() -> None:
    """A worker's start: Ctrl-C and SIGTERM are the parent's to handle (it stops the workers);
    matplotlib is imported and its fonts loaded now, while the parent simulates."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    import io

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(1, 1))
    ax.set_title("x")
    fig.savefig(io.BytesIO(), format="png")  # fonts, text layout and the PNG writer loaded
    plt.close(fig)


def _ready() -> None:
    """A no-op job: submitted at once so the workers start (and import) at once."""


class FigurePool:
    """Processes that draw figures in parallel while the caller goes on.

    Made before the work whose figures it will draw (a command makes it first): the workers
    are forked then, each imports matplotlib at once, and the figures of :meth:`draw` are drawn
    as soon as they are submitted, while the caller writes its other files.  Only where forking
    is safe and useful (Linux, this process single-threaded, two cores or more); otherwise
    :meth:`draw` draws here, one figure after the other: the same files either way.

    A context manager: leaving it stops the workers (at once on an error or Ctrl-C).
    """

    def __init__(self, processes: int | None = None) -> None:
        n = min(POOL_PROCESSES if processes is None else processes, os.cpu_count() or 1)
        self._executor = None
        if n >= 2 and sys.platform.startswith("linux") and _single_threaded():
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self._executor = ProcessPoolExecutor(
                n, mp_context=multiprocessing.get_context("fork"), initializer=_worker_start
            )
            self._executor.submit(_ready)  # forks the workers now (they import meanwhile)

    @property
    def parallel(self) -> bool:
        """Whether figures are drawn in worker processes."""
        return self._executor is not None

    def draw(self, jobs: Sequence[Job]) -> Callable[[], list[Path]]:
        """Start drawing ``jobs``; returns a function that waits and returns their paths (in
        order), re-raising a job's error."""
        if self._executor is None:
            paths = [fn(*args) for fn, args in jobs]
            return lambda: paths
        # the largest first, so two workers finish close together
        order = sorted(range(len(jobs)), key=lambda i: _COST.get(jobs[i][0].__name__, 1.0))
        futures = {i: self._executor.submit(jobs[i][0], *jobs[i][1]) for i in reversed(order)}
        return lambda: [futures[i].result() for i in range(len(jobs))]

    def close(self, *, cancel: bool = False) -> None:
        """Stop the workers (``cancel``: at once, dropping what is being drawn)."""
        executor, self._executor = self._executor, None
        if executor is None:
            return
        if cancel:
            for proc in list((getattr(executor, "_processes", None) or {}).values()):
                proc.terminate()
        executor.shutdown(wait=True, cancel_futures=cancel)

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(cancel=exc_type is not None)


#: Relative drawing cost of each figure (measured: inputs ~0.8 s, errors ~0.5 s, ...).
_COST = {
    "plot_inputs": 4.0,
    "plot_errors": 2.5,
    "plot_ellipsoid": 2.0,
    "plot_xy": 1.2,
    "plot_slip": 1.0,
}


def figure_pool(processes: int | None = None) -> FigurePool:
    """Worker processes that draw a compare's figures in parallel (a :class:`FigurePool`, a
    context manager): make it before the compare, so the workers import matplotlib meanwhile,
    and pass it to ``result.write(out, pool=pool)`` or ``result.plot(out, pool=pool)``.  Where
    forking is not safe (not Linux, threads running, one core) the figures are drawn in this
    process; the files are the same either way.

    Examples
    --------
    >>> import slipbench.api as api
    >>> with api.figure_pool() as pool:
    ...     res = api.compare("configs/paper.yaml", runs=2, controllers=["canudas"])
    ...     paths = res.plot("out/doc-figures", pool=pool)
    >>> [p.name for p in paths]
    ['xy.png', 'slip.png', 'errors.png', 'inputs.png', 'ellipsoid.png']
    """
    return FigurePool(processes)
