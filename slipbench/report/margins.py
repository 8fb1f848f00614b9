"""What ``slipbench margins`` writes: margins.csv, margins.md, margins.json and one figure per axis.

The functions take a margins result by its attributes (``margins``: rows with ``.row()``,
``evaluations``, ``meta()``, ``title``, ``controllers``, ``axes``), not its type, so this module
imports nothing of :mod:`slipbench.experiments`.  Every function returns text or writes files
atomically; numbers are formatted locale-free.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from slipbench.closedloop.traces import format_number as _num
from slipbench.io import csv_cell, json_text
from slipbench.report.tables import md_text, plant_line

__all__ = [
    "CSV_COLUMNS",
    "margin_text",
    "margins_csv",
    "margins_document",
    "margins_json",
    "margins_markdown",
    "plant_of",
    "plot_margins",
    "write_margins",
]

#: Columns of margins.csv (a margin or first failure that does not exist is empty).
CSV_COLUMNS = (
    "controller",
    "axis",
    "unit",
    "margin",
    "first_fail",
    "bounded",
    "monotone",
    "direction",
    "ideal_metric",
    "metric_limit",
    "evaluations",
    "criterion",
    "runs",
    "seed",
)


def plant_of(result) -> str | None:
    """The :func:`~slipbench.report.tables.plant_line` of a margins result's physical plant
    (its ``prepared.scenario.physics``), None for the kinematic plant."""
    prepared = getattr(result, "prepared", None)
    scenario = getattr(prepared, "scenario", None)
    return plant_line(getattr(scenario, "physics", None))


def margins_csv(result) -> str:
    """One row per controller and axis (:data:`CSV_COLUMNS`)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    extra = {"criterion": result.criterion.text, "runs": result.runs, "seed": result.seed}
    for m in result.margins:
        row = {**m.row(), **extra}
        w.writerow([csv_cell(row[c], _num) for c in CSV_COLUMNS])
    return buf.getvalue()


def margins_json(result) -> str:
    """margins.json: :func:`margins_document` as text (strict JSON: a value that does not exist
    or is not finite is ``null``)."""
    return json_text(margins_document(result), indent=2) + "\n"


def margins_document(result) -> dict:
    """The object of margins.json: the provenance (``meta()``), the margins and every
    evaluation."""
    return {
        **result.meta(),
        "margins": [m.row() for m in result.margins],
        "evaluations": [
            {
                "controller": e.controller,
                "axis": e.axis,
                "value": e.value,
                "metric": e.metric,
                "diverged_runs": e.diverged,
                "passed": e.passed,
            }
            for e in result.evaluations
        ],
    }


def margin_text(m) -> str:
    """A margin as margins.md shows it (``>= v``/``<= v`` unbounded, ``not monotone``)."""
    if m.margin is None:
        return "fails on the ideal plant"
    text = f"{m.margin:.4g}"
    if not m.bounded:
        text = f">= {text}" if not m.row()["direction"].startswith("smallest") else f"<= {text}"
    if not m.monotone:
        text += " (not monotone)"
    return text


def margins_markdown(result) -> str:
    """margins.md: controllers as rows, axes as columns, then what each column means."""
    meta = result.meta()
    axes = meta["axes"]
    head = ["controller", *(f"{a} [{axes[a]['unit']}]" for a in result.axes)]
    lines = [
        f"## {md_text(result.title)}",
        "",
        f"Criterion: {md_text(result.criterion.describe())} ({md_text(result.criterion.text)}). "
        f"Each axis alone, the others ideal; {result.runs} runs of seed {result.seed}, the same "
        "noise for every controller. Simulation estimates, not certified: the certificate "
        "covers the ideal plant only.",
        "",
        *([plant, ""] if (plant := plant_of(result)) is not None else []),
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for c in result.controllers:
        cells = [md_text(c)]
        for a in result.axes:
            cells.append(margin_text(result.margin(c, a)))
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    for a in result.axes:
        lines.append(f"- {a}: {md_text(axes[a]['margin_is'])} ({axes[a]['key']})")
    lines.append(
        "- `>= v` (`<= v` for accel): no scanned value failed; `not monotone`: a scanned value "
        "beyond the first failure passed again (the margin is the first edge)."
    )
    for name, why in meta["left_out"].items():
        lines.append(f"- {md_text(name)} left out: {md_text(why)}")
    return "\n".join(lines) + "\n"


def plot_margins(result, out_dir: Path) -> list[Path]:
    """One PNG per axis, ``margins_<axis>.png``: the criterion's metric of every evaluation
    against the axis value, one curve per controller, failing points hollow, each margin a
    dashed vertical line in the controller's colour."""
    from slipbench.report.figures import pyplot, save_png
    from slipbench.report.styles import style as curve_style

    plt = pyplot()
    meta = result.meta()
    metric = result.criterion.metric
    written = []
    for a in result.axes:
        info = meta["axes"][a]
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        fig.subplots_adjust(left=0.12, right=0.97, bottom=0.12, top=0.9)
        for c in result.controllers:
            style = curve_style(c).kwargs()
            pts = sorted(
                (e.value, e.metric, e.passed)
                for e in result.evaluations
                if e.controller == c and e.axis == a
            )
            seen = {}
            for v, y, ok in pts:  # one point per value (a value scanned and bisected twice)
                seen[v] = (y, ok)
            xs = [v for v in seen if math.isfinite(seen[v][0])]
            ys = [seen[v][0] for v in xs]
            ax.plot(xs, ys, label=c, color=style["color"], ls=style["ls"], lw=1.2)
            ok_x = [v for v in xs if seen[v][1]]
            bad_x = [v for v in xs if not seen[v][1]]
            ax.plot(ok_x, [seen[v][0] for v in ok_x], "o", ms=3.5, color=style["color"])
            ax.plot(bad_x, [seen[v][0] for v in bad_x], "o", ms=4, mfc="none", color=style["color"])
            m = result.margin(c, a)
            if m.margin is not None:
                ax.axvline(m.margin, color=style["color"], ls="--", lw=0.9, alpha=0.8)
        if info["log_scale"]:
            ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"{a}: {info['key']} [{info['unit']}]")
        ax.set_ylabel(f"mean {metric}")
        ax.set_title(
            f"{result.prepared.name}: {metric} against {a} ({result.runs} runs); dashed: "
            f"margin, hollow: fails {result.criterion.text}",
            fontsize=8,
        )
        ax.legend(loc="best", fontsize=7)
        written.append(save_png(fig, out_dir / f"margins_{a}.png"))
    return written


def write_margins(result, out_dir: Path, *, plots: bool = True) -> list[Path]:
    """margins.csv, margins.md, margins.json and (with ``plots``) the figures; the paths."""
    from slipbench.io import write_text

    written = [
        write_text(out_dir / "margins.csv", margins_csv(result)),
        write_text(out_dir / "margins.md", margins_markdown(result)),
        write_text(out_dir / "margins.json", margins_json(result)),
    ]
    if plots:
        written += plot_margins(result, out_dir)
    return written
