"""Table, JSON and figure of the robustness study (:mod:`slipbench.studies.robustness`),
read from the results' attributes: report/ imports nothing of experiments/."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from slipbench.io import json_text, write_text
from slipbench.report.figures import pyplot, save_png

__all__ = ["robustness_markdown", "write_robustness"]


def _num(x: float, fmt: str = ".4g") -> str:
    return format(x, fmt) if math.isfinite(x) else "n/a"


def robustness_markdown(cases: Sequence) -> str:
    """The study as Markdown: one table of tolerances, one of the closed loop per case."""
    lines = [
        "# Slip-estimation error: what is certified and what the simulation shows",
        "",
        "delta* and the robust designs are certified for the LPV model (14) with |i - i_hat| <= "
        "delta (invariance of E(P)); the closed-loop figures are simulation estimates "
        "(nonlinear plant, means over the runs).",
        "",
        "| case | nominal mu | nominal delta* (refuted at) | largest delta certified robustly "
        "| mu at it | share of samples beyond delta* |",
        "|---|---|---|---|---|---|",
    ]
    for c in cases:
        at = [d for d in c.designs if d.certified and d.delta == c.largest_certified]
        lines.append(
            f"| {c.label} | {_num(c.nominal_mu)} | {_num(c.nominal_tolerated)} "
            f"({_num(c.nominal_refuted)}) | {_num(c.largest_certified)} "
            f"| {_num(at[0].mu) if at else 'n/a'} "
            f"| {_num(100 * c.exceed_share, '.1f')} % of {c.exceed_samples} |"
        )
    for c in cases:
        lines += ["", f"## {c.label}", "", "Robust designs (mu against delta):", ""]
        lines += [
            "| delta | certified | mu | delta* of the design | reason |",
            "|---|---|---|---|---|",
        ]
        for d in c.designs:
            reason = d.reason.replace("|", "\\|")[:120]
            lines.append(
                f"| {d.delta:g} | {'yes' if d.certified else 'no'} | {_num(d.mu)} "
                f"| {_num(d.slip_error_tolerated)} | {reason} |"
            )
        if c.closed_loop:
            metrics = list(c.closed_loop[0].values)  # the study's order
            e0 = ", ".join(f"{x:.4g}" for x in c.initial_error)
            lines += [
                "",
                f"Closed loop of `adaptive`, {c.runs} runs, e(0) = [{e0}] (inside both "
                "ellipsoids):",
                "",
                "| design | slip-estimate noise | " + " | ".join(metrics) + " |",
                "|---|---|" + "---|" * len(metrics),
            ]
            for r in c.closed_loop:
                cells = " | ".join(_num(r.values[m]) for m in metrics)
                lines.append(f"| {r.design} | {r.noise} | {cells} |")
    return "\n".join(lines) + "\n"


def _figure(cases: Sequence, path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for c in cases:
        pts = [d for d in c.designs if d.certified]
        line = ax.plot(
            [0.0] + [d.delta for d in pts],
            [c.nominal_mu] + [d.mu for d in pts],
            "o-",
            label=c.label,
        )[0]
        ax.axvline(c.nominal_tolerated, color=line.get_color(), ls=":", lw=1)
    ax.set_yscale("log")
    ax.set_xlabel("slip-estimate error bound delta [-]")
    ax.set_ylabel("mu of the robust design (40)")
    ax.set_title("Robust designs up to the largest delta that certifies (dotted: nominal delta*)")
    ax.legend()
    fig.tight_layout()
    return save_png(fig, path)


def write_robustness(cases: Sequence, out: Path) -> list[Path]:
    """Write ``robustness.md``, ``robustness.json`` and ``mu_vs_delta.png`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    md = write_text(out / "robustness.md", robustness_markdown(cases))
    js = write_text(
        out / "robustness.json", json_text([c.to_json() for c in cases], indent=1) + "\n"
    )
    return [md, js, _figure(cases, out / "mu_vs_delta.png")]
