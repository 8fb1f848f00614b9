"""Table, CSV and JSON of the physics study (:mod:`slipbench.studies.physics`), read from
the result's attributes and methods: report/ imports nothing of experiments/."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from slipbench.closedloop.traces import format_number
from slipbench.io import json_text, write_text

__all__ = ["metric_markdown", "physics_csv", "physics_markdown", "write_physics"]

#: Significant digits of the Markdown tables.
_DIGITS = ".3g"


def _num(x: float | None, fmt: str = _DIGITS) -> str:
    return format(x, fmt) if x is not None and math.isfinite(x) else "n/a"


def _pct(x: float) -> str:
    return f"{100 * x:+.1f} %" if math.isfinite(x) else "n/a"


def _where(cell) -> str:
    return f"| {cell.plant} | {cell.terrain or '— (simulation.slip)'} |"


def _metric_table(study, design: str, metric: str) -> list[str]:
    """Rows plant/terrain, columns controllers; the rms tables end with the ranking."""
    names = study.controllers
    unit = study.unit(metric)
    rank = metric == "rms_e_y"
    head = "| plant | terrain | " + " | ".join(names) + (" | ranking |" if rank else " |")
    lines = [f"#### {metric} [{unit}]", "", head, "|---|---|" + "---|" * (len(names) + rank)]
    for c in study.cells:
        if c.design != design:
            continue
        cells = []
        for n in names:
            v = c.values.get(n, {})
            if metric not in v:
                cells.append("—")
            elif not math.isfinite(v[metric]) and v.get("diverged_fraction") == 1.0:
                cells.append("all diverge")
            else:
                cells.append(_num(v[metric]))
        tail = f" | {_ranking(study, c)} |" if rank else " |"
        lines.append(_where(c) + " " + " | ".join(cells) + tail)
    return [*lines, ""]


def _ranking(study, cell) -> str:
    """``a < b < c``, then the controllers whose every run diverged."""
    order = study.ranking(cell)
    lost = [n for n in order if not math.isfinite(cell.values[n]["rms_e_y"])]
    text = " < ".join(n for n in order if n not in lost)
    if lost:
        text += ("; " if text else "") + f"all diverge: {', '.join(lost)}"
    return text


def _agreement_table(study, design: str, metric: str) -> list[str]:
    """Rows terrains, columns controllers: ``traction / mujoco (difference)``."""
    rows = [a for a in study.agreement() if a.design == design and a.metric == metric]
    if not rows:
        return []
    names = [n for n in study.controllers if any(a.controller == n for a in rows)]
    unit = study.unit(metric)
    kind = "relative difference" if rows[0].relative else "difference"
    lines = [
        f"#### {metric} [{unit}]: traction / mujoco ({kind})",
        "",
        "| terrain | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for floor in study.terrains:
        cells = []
        for n in names:
            a = next((a for a in rows if a.terrain == floor.name and a.controller == n), None)
            if a is None:
                cells.append("—")
                continue
            d = _pct(a.difference) if a.relative else _num(a.difference, "+.3g")
            cells.append(f"{_num(a.traction)} / {_num(a.mujoco)} ({d})")
        lines.append(f"| {floor.name} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def metric_markdown(study, metric: str) -> str:
    """The table of ``metric`` for each design of ``study``, headed by the design."""
    lines = []
    for d in study.designs:
        lines += [f"### {d.label} (mu {_num(d.mu, '.6g')}), {study.runs} runs per cell", ""]
        lines += _metric_table(study, d.label, metric)
    return "\n".join(lines)


def physics_markdown(study) -> str:
    """The study as Markdown: designs, terrains, one table per design and metric, the
    traction-against-MuJoCo tables and the warnings."""
    lines = [
        f"# Physics study: {study.config}",
        "",
        f"{study.runs} runs per cell (seed {study.seed}, the same noise in every cell); "
        f"plants {', '.join(study.plants)}; wall time {study.elapsed_s:.0f} s.",
        "Simulation estimates, not certified bounds: means over the runs that did not diverge "
        "(diverged_fraction and ellipsoid_exit_fraction over every run); n/a where no run "
        "counts, — where the plant has no such metric.",
        "",
    ]
    if study.command:
        lines += ["```bash", study.command, "```", ""]
    lines += [
        "| design | mu | δ* (slip-estimate error tolerated) | e(0)' P e(0) | synth warns |",
        "|---|---|---|---|---|",
    ]
    for d in study.designs:
        warns = "yes (excludes 0)" if d.range_warning else "no"
        lines.append(
            f"| {d.label} | {_num(d.mu, '.6g')} | {_num(d.slip_error_tolerated, '.4g')} "
            f"| {_num(d.initial_level, '.3g')} | {warns} |"
        )
    if study.terrains:
        lines += ["", "| terrain | what | share of the reference path on its patch |"]
        lines.append("|---|---|---|")
        for f in study.terrains:
            share = study.patch_share.get(f.name, 0.0)
            lines.append(f"| {f.name} | {f.label} | {_num(100 * share, '.0f')} % |")
    for d in study.designs:
        lines += ["", f"## {d.label}", ""]
        for m in study.metrics():
            lines += _metric_table(study, d.label, m)
    agreement = study.agreement()
    if agreement:
        lines += ["## Traction against MuJoCo", ""]
        metrics = dict.fromkeys(a.metric for a in agreement)
        for d in study.designs:
            lines += [f"### {d.label}", ""]
            for m in metrics:
                lines += _agreement_table(study, d.label, m)
    if study.left_out:
        lines += ["## Left out", ""]
        lines += [f"- {k}: {v}" for k, v in study.left_out.items()]
        lines.append("")
    warnings = study.warnings()
    if warnings:
        lines += ["## Warnings", "", "```text"]
        lines += [f"slipbench: warning: {w}" for w in warnings]
        lines += ["```", ""]
    return "\n".join(lines).rstrip("\n") + "\n"


def physics_csv(study) -> str:
    """``design,slip_lo,slip_hi,plant,terrain,controller,metric,mean,finished_runs``: one row
    per cell, controller and metric (``mean`` ``nan`` where no run counts)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        [
            "design",
            "slip_lo",
            "slip_hi",
            "plant",
            "terrain",
            "controller",
            "metric",
            "mean",
            "finished_runs",
        ]
    )
    slips = {d.label: d.slip for d in study.designs}
    for c in study.cells:
        lo, hi = slips[c.design]
        for name, values in c.values.items():
            for m, v in values.items():
                w.writerow(
                    [
                        c.design,
                        format_number(lo),
                        format_number(hi),
                        c.plant,
                        c.terrain,
                        name,
                        m,
                        format_number(v),
                        c.finished[name],
                    ]
                )
    return buf.getvalue()


def write_physics(study, out: Path) -> list[Path]:
    """Write ``physics.md``, ``physics.csv`` and ``physics.json`` into ``out``."""
    return [
        write_text(out / "physics.md", physics_markdown(study)),
        write_text(out / "physics.csv", physics_csv(study)),
        write_text(out / "physics.json", json_text(study.to_json())),
    ]
