"""Figures (PNG, one style) after the paper's: XY paths (Fig. 4a), slip (4b), errors (5), wheel
speeds and virtual inputs (6), and 2-D cuts of the invariant ellipsoid with Psi and the state box
(3).  Monte Carlo figures show the median over runs with a 5-95 % band.  Colours and line styles
come from the controller registry.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.bands import Bands
from slipbench.closedloop.traces import Traces
from slipbench.io import atomic_path

__all__ = [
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
    """Colour and line style of a controller, from the registry."""
    from slipbench.closedloop.controllers import registry

    entry = registry.get(name)
    return {"color": entry.color, "ls": entry.linestyle}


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


def _figure_legend(fig, ax, ncol: int = 6) -> None:
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(
        handles, labels, loc="lower center", ncol=ncol, bbox_to_anchor=(0.5, 0.0), frameon=False
    )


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


def plot_all(
    out: Path,
    all_traces: Mapping[str, Traces],
    all_bands: Mapping[str, Bands],
    *,
    P: NDArray,
    error_max,
    performance_box,
    slip_bounds,
    max_wheel_speed: float,
) -> list[Path]:
    """Write every figure into ``out``; returns their paths."""
    out = Path(out)
    first = next(iter(all_traces.values()))
    shown = all_traces.get("adaptive", first)
    return [
        plot_xy(all_traces, out / "xy.png"),
        plot_slip(first, slip_bounds, out / "slip.png"),
        plot_errors(all_bands, out / "errors.png"),
        plot_inputs(first, all_bands, max_wheel_speed, out / "inputs.png"),
        plot_ellipsoid(P, error_max, performance_box, out / "ellipsoid.png", shown),
    ]
