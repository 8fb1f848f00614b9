"""``report.html``: one self-contained file per ``compare``, ``sweep`` or ``margins`` (no network,
no script).

Figures are the PNGs the command wrote, inlined as base64 ``data:`` URIs; tables are plain HTML;
the config is its validated YAML.  Everything shown is escaped.
"""

from __future__ import annotations

import base64
import functools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from html import escape
from pathlib import Path

__all__ = [
    "Claim",
    "compare_report",
    "margins_report",
    "margins_section",
    "paper_claims",
    "sweep_report",
    "write_report",
]

_STYLE = """
body { font-family: sans-serif; margin: 2em auto; max-width: 1200px; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.8em; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
.ok { color: #1a7f37; font-weight: bold; } .no { color: #b42318; font-weight: bold; }
.note { color: #555; font-size: 0.9em; }
"""


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and whether this run reproduces it (None: cannot tell)."""

    text: str
    holds: bool | None
    detail: str


def _mean(summaries: Mapping, ctrl: str, metric: str) -> float | None:
    s = summaries.get(ctrl, {}).get(metric)
    if s is None or s.runs == 0 or math.isnan(s.mean):
        return None
    return float(s.mean)


def _one(names: Sequence[str]) -> str:
    """The first of the registry's ``names`` of a role ("" when none is registered)."""
    return names[0] if names else ""


def paper_claims(summaries: Mapping[str, Mapping]) -> list[Claim]:
    """The paper's claims of section 4, checked on a compare's means (simulation estimates).

    The controllers are the registry's roles, never names written here: the paper's law (the
    one its certificate covers, ``certified="scheduled"``), its baselines by their reference
    (``[8]``, ``[13]``), and as "the others" every controller that runs no synthesised gain
    (and a recorded run's column).
    """
    from slipbench.closedloop.controllers import registry

    m = functools.partial(_mean, summaries)
    law = _one(registry.names(certified="scheduled"))
    ref8, ref13 = _one(registry.names(reference="[8]")), _one(registry.names(reference="[13]"))
    out = []
    a, c8, c13 = (m(x, "rms_e_y") for x in (law, ref8, ref13))
    if None not in (a, c8, c13):
        out.append(
            Claim(
                "Slip-aware laws beat [8] (lateral error)",
                a < c8 and c13 < c8,
                f"rms_e_y: {law} {a:.4g}, {ref13} {c13:.4g}, {ref8} {c8:.4g} m",
            )
        )
    designs = set(registry.names(needs_gains=True))
    others = {c: m(c, "rms_e_y") for c in summaries if c not in designs}
    others = {c: v for c, v in others.items() if v is not None}
    if a is not None and others:
        best = min(others, key=others.get)
        out.append(
            Claim(
                f"The {law} law has the smallest (lateral) error",
                a < others[best],
                f"rms_e_y: {law} {a:.4g} m; best other: {best} {others[best]:.4g} m",
            )
        )
    va = m(law, "virtual_tv")
    tv = {c: m(c, "virtual_tv") for c in others}
    tv = {c: v for c, v in tv.items() if v is not None}
    if va is not None and tv:
        best = min(tv, key=tv.get)
        out.append(
            Claim(
                f"The {law} law's virtual inputs are the smoothest",
                va < tv[best],
                f"virtual_tv: {law} {va:.4g}; smoothest other: {best} {tv[best]:.4g}",
            )
        )
    sv, sat = m(law, "state_violation_fraction"), m(law, "saturation_fraction")
    if sv is not None and sat is not None:
        out.append(
            Claim(
                f"The {law} law keeps the state box and the input bound",
                sv == 0 and sat == 0,
                f"state_violation_fraction {sv:.3g}, saturation_fraction {sat:.3g}",
            )
        )
    return out


def _table(header: Sequence[str], rows: Iterable[Sequence]) -> str:
    head = "".join(f"<th>{escape(str(h))}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{escape(str(c))}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _figures(paths: Iterable[Path]) -> str:
    parts = []
    for p in paths:
        data = base64.b64encode(Path(p).read_bytes()).decode("ascii")
        name = escape(Path(p).name)
        parts.append(
            f'<figure><img alt="{name}" src="data:image/png;base64,{data}">'
            f"<figcaption>{name}</figcaption></figure>"
        )
    return "".join(parts) or '<p class="note">No figures (--no-plots).</p>'


def _page(title: str, sections: Sequence[tuple[str, str]], command: str) -> str:
    from slipbench import __version__

    when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    body = "".join(f"<h2>{escape(h)}</h2>{html}" for h, html in sections)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{escape(title)}</title><style>{_STYLE}</style></head><body>"
        f"<h1>{escape(title)}</h1>"
        f'<p class="note">slipbench {escape(__version__)}, {when}. Command: '
        f"<code>{escape(command)}</code></p>{body}</body></html>\n"
    )


def _slip_rows(prefix: str, slip) -> list[tuple[str, str]]:
    """The certificate table's rows of a design's slip-estimate error figures."""
    if slip is None:
        return [(f"{prefix}slip-estimate error tolerated", "not stored in the artefact")]
    a, d = slip.analysis, f"{slip.analysis.delta:.4g}"
    refuted = f"{slip.refuted:.6g}" if math.isfinite(slip.refuted) else "no counterexample"
    state = "invariant" if a.invariant else ("refuted" if a.refuted else "not certified")
    return [
        (f"{prefix}slip_error_tolerated (delta*)", f"{slip.tolerated:.6g}"),
        (f"{prefix}slip_error_refuted", refuted),
        (f"{prefix}E(P) at delta_a = {d} ({slip.basis})", state),
        (f"{prefix}ultimate level r^2 at delta_a", f"{a.ultimate_level:.6g}"),
        (f"{prefix}mu' (homogeneous decrease) at delta_a", f"{a.mu_homogeneous:.6g}"),
    ]


def compare_report(result, figures: Sequence[Path], command: str) -> str:
    """The HTML of a :class:`~slipbench.experiments.compare.CompareResult`."""
    from slipbench.closedloop.metrics import ESTIMATOR_METRICS, METRICS, PHYSICS_METRICS
    from slipbench.config import dump_yaml
    from slipbench.design.certificate import FIGURES
    from slipbench.design.tolerance import SCOPE
    from slipbench.report.tables import LABEL, cell, metric_names, plant_line

    g, prep = result.gains, result.prepared
    fixed = g.fixed
    prov = [
        ("artefact", str(g.path) if g.path is not None else "(in memory)"),
        ("config_sha256", g.config_sha256),
        ("data_sha256", g.data_sha256),
        ("solver / status", f"{g.solver} / {g.status}"),
        ("created (UTC)", g.created_utc),
        ("slipbench version of the solve", g.slipbench_version),
        ("mu (certified cost bound on Psi)", f"{g.mu:.6g}"),
        (
            "mu of the unscheduled design (lmi_fixed)",
            "not stored"
            if fixed is None
            else (f"{fixed.mu:.6g}" if fixed.certified else fixed.status),
        ),
    ]
    cert = g.certificate
    cert_rows = [(k, f"{getattr(cert, k):.6g}") for k in FIGURES]
    cert_rows.append(("passed", "yes" if cert.passed else "NO"))
    cert_rows += _slip_rows("", g.slip)
    if fixed is not None and fixed.certified:
        cert_rows += _slip_rows("lmi_fixed: ", fixed.slip)
    ctrls = list(result.summaries)
    units = {**METRICS, **PHYSICS_METRICS, **ESTIMATOR_METRICS}
    metric_rows = [
        (
            f"{m} [{units[m][0]}]",
            *(cell(result.summaries[c][m]) if m in result.summaries[c] else "n/a" for c in ctrls),
        )
        for m in metric_names(result.summaries)
    ]
    heads = [plant_line(result.scenario.physics), *result.estimator_lines()]
    plant_html = "".join(f"<p><strong>{escape(h)}</strong></p>" for h in heads if h is not None)
    notes = []
    warning = result.initial_error_warning()
    if warning:
        notes.append(warning)
    notes += [f"{k} left out: {v}" for k, v in result.left_out.items()]
    notes += result.clip_warnings()
    notes += [f"{k}: recorded run {v} (one run, no interval)" for k, v in result.logs.items()]
    advice = result.bound_advice()
    if advice is not None:
        notes.append(advice.line())
    claims = paper_claims(result.summaries)
    if prep.name == "paper" and claims:
        rows = "".join(
            f'<tr><td>{escape(c.text)}</td><td class="{"ok" if c.holds else "no"}">'
            f"{'reproduced' if c.holds else 'not reproduced'}</td><td>{escape(c.detail)}</td></tr>"
            for c in claims
        )
        claims_html = (
            "<table><thead><tr><th>claim</th><th>verdict</th><th>numbers</th></tr></thead>"
            f"<tbody>{rows}</tbody></table>"
        )
    else:
        claims_html = '<p class="note">Shown for the paper config (configs/paper.yaml) only.</p>'
    sections = [
        (
            "Metrics",
            f'<p class="note">{escape(LABEL)}</p>'
            + plant_html
            + _table(["metric [unit]", *ctrls], metric_rows)
            + "".join(f'<p class="note">{escape(n)}</p>' for n in notes),
        ),
        ("The paper's claims", claims_html),
        ("Figures", _figures(figures)),
        ("Design: provenance and mu", _table(["item", "value"], prov)),
        (
            "Certificate (slipbench's numpy check)",
            _table(["figure", "value"], cert_rows)
            + f'<p class="note">The slip-estimate error figures are {escape(SCOPE)}.</p>',
        ),
        ("Config", f"<pre>{escape(dump_yaml(prep.config))}</pre>"),
    ]
    title = f"slipbench compare: {prep.name}, {result.runs} runs, seed {result.seed}"
    return _page(title, sections, command)


def sweep_report(result, config, figures: Sequence[Path], command: str) -> str:
    """The HTML of a :class:`~slipbench.api.SweepResult` of ``config``."""
    from slipbench.config import dump_yaml

    rows = [
        (
            label,
            r.status.value,
            "" if r.mu is None or r.status != "certified" else f"{r.mu:.6g}",
            r.reason,
        )
        for label, r in zip(result.labels(), result.results, strict=True)
    ]
    verdicts = result.verdicts
    verdict_html = (
        "<ul>" + "".join(f"<li>{escape(v.line())}</li>" for v in verdicts) + "</ul>"
        if verdicts
        else '<p class="note">No tuning verdict (run the sweep with --compare and the '
        "baselines).</p>"
    )
    sections = [
        ("Points", _table(["point", "status", "mu", "reason"], rows)),
        ("Tuning verdict", verdict_html),
        ("Figures", _figures(figures)),
        ("Base config", f"<pre>{escape(dump_yaml(config))}</pre>"),
    ]
    return _page(f"slipbench sweep: {config.name}, {len(rows)} points", sections, command)


def margins_section(result) -> str:
    """The HTML of the margins of a margins result (its attributes, see
    :mod:`slipbench.report.margins`): the table, the criterion and what each axis means."""
    from slipbench.report.margins import margin_text, plant_of

    meta = result.meta()
    plant = plant_of(result)
    axes = meta["axes"]
    rows = [
        (c, *(margin_text(result.margin(c, a)) for a in result.axes)) for c in result.controllers
    ]
    header = ["controller", *(f"{a} [{axes[a]['unit']}]" for a in result.axes)]
    notes = [
        f"Criterion {result.criterion.text}: {result.criterion.describe()}. Each axis alone, the "
        f"others ideal; {result.runs} runs of seed {result.seed}, the same noise for every "
        "controller and plant. Simulation estimates: the certificate covers the ideal plant only.",
        *(f"{a}: {axes[a]['margin_is']} ({axes[a]['key']})" for a in result.axes),
        ">= v (<= v for accel): no scanned value failed; not monotone: a scanned value beyond "
        "the first failure passed again.",
        *(f"{k} left out: {v}" for k, v in meta["left_out"].items()),
    ]
    plant_html = "" if plant is None else f"<p><strong>{escape(plant)}</strong></p>"
    return (
        plant_html
        + _table(header, rows)
        + "".join(f'<p class="note">{escape(n)}</p>' for n in notes)
    )


def margins_report(result, figures: Sequence[Path], command: str) -> str:
    """The HTML of a :class:`~slipbench.experiments.margins.MarginsResult`."""
    from slipbench.config import dump_yaml

    prep = result.prepared
    sections = [
        ("Margins", margins_section(result)),
        ("Figures", _figures(figures)),
        ("Config", f"<pre>{escape(dump_yaml(prep.config))}</pre>"),
    ]
    title = f"slipbench margins: {prep.name}, {result.runs} runs, seed {result.seed}"
    return _page(title, sections, command)


def write_report(result, out_dir: Path | str, figures=(), command: str = "") -> Path:
    """Write ``report.html`` (one self-contained file, with ``figures`` inlined and the
    ``command`` that made it) of a :class:`~slipbench.CompareResult`,
    :class:`~slipbench.SweepResult` or :class:`~slipbench.MarginsResult` into ``out_dir``: its
    ``.write_report(out_dir, figures, command)``; returns the path.  ``result.write(out_dir,
    report=command)`` writes it together with the result's other files.

    Examples
    --------
    >>> import slipbench
    >>> res = slipbench.compare("configs/paper.yaml", runs=2, controllers=["canudas"])
    >>> slipbench.write_report(res, "out/doc-report").name
    'report.html'
    """
    return result.write_report(out_dir, figures, command)
