"""Result tables: the text files ``compare``, ``sim`` and ``sweep`` write, as strings.

``metrics.csv`` (long form), ``metrics.md`` (the table ``compare`` prints), ``metrics.json``,
``per_run.csv`` (``trace.csv`` is :mod:`slipbench.closedloop.traces`'s).  Every function returns
text; numbers are formatted locale-free so equal numbers give equal bytes.  A non-finite value
(a metric whose sums overflowed, say) is ``n/a`` in a table and ``null`` in JSON:
:func:`json_text` (from :mod:`slipbench.io`) is the one JSON writer of the package.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterator, Mapping

from numpy.typing import NDArray

from slipbench.closedloop.metrics import ESTIMATOR_METRICS, METRICS, PHYSICS_METRICS, Summary
from slipbench.closedloop.traces import format_number as _num
from slipbench.io import json_text

__all__ = [
    "LABEL",
    "cell",
    "json_text",
    "md_text",
    "metric_names",
    "metrics_csv",
    "metrics_document",
    "metrics_json",
    "metrics_markdown",
    "per_run_csv",
    "per_run_csv_pieces",
    "plant_line",
    "plant_meta",
]

LABEL = (
    "Simulation estimates (not certified): mean over the runs that did not diverge, with the 95 % "
    "t-interval of the mean; same noise per run for every controller."
)


#: Unit and description of every metric a table may show.
_UNITS = {**METRICS, **PHYSICS_METRICS, **ESTIMATOR_METRICS}


def metric_names(tables: Mapping[str, Mapping]) -> tuple[str, ...]:
    """The rows of a table of ``tables`` (per controller, metric -> anything): every metric of
    :data:`~slipbench.closedloop.metrics.METRICS`, then those of
    :data:`~slipbench.closedloop.metrics.PHYSICS_METRICS` some controller has (a physical
    plant's runs), then those of :data:`~slipbench.closedloop.metrics.ESTIMATOR_METRICS` (a
    slip estimator's); the kinematic plant's and the oracle's tables are as they were."""
    extra = [
        m for m in (*PHYSICS_METRICS, *ESTIMATOR_METRICS) if any(m in t for t in tables.values())
    ]
    return (*METRICS, *extra)


def plant_line(physics) -> str | None:
    """One line saying which physical plant ran (``physics``: a
    :class:`~slipbench.closedloop.plants.body.Physics`), None for the kinematic plant (whose
    tables say nothing of it, as before)."""
    if physics is None:
        return None
    opts = physics.options
    if opts.get("model"):
        step = f"{opts['timestep']:g} s" if opts.get("timestep") else "the model's own"
        return (
            f"plant: {physics.kind} (model {opts['model']}, its own robot and floor; "
            f"physics step {step}); the slip is measured, simulation.slip is not used"
        )
    t, b = physics.terrain, physics.body
    patches = len(t.patches)
    floor = f"mu {t.friction:g}, c_rr {t.rolling_resistance:g}"
    floor += f", {patches} patch{'es' if patches != 1 else ''}" if patches else ", no patches"
    robot = (
        f"r {b.wheel_radius:g} m, {b.mass:.4g} kg, {b.wheel_torque:.4g} N m per wheel, "
        f"caster {b.caster_offset:g} m"
    )
    step = ""
    if physics.kind == "mujoco":
        step = f"; physics step {opts.get('timestep') or 0.001:g} s"
    return (
        f"plant: {physics.kind} ({floor}; generated robot: {robot}{step}); the slip is "
        "measured, simulation.slip is not used"
    )


def plant_meta(physics) -> dict:
    """What ``metrics.json`` records of a physical plant (empty for the kinematic one)."""
    if physics is None:
        return {}
    t = physics.terrain
    return {
        "plant": {
            "kind": physics.kind,
            "body": dict(vars(physics.body)),
            "terrain": {
                "friction": t.friction,
                "rolling_resistance": t.rolling_resistance,
                "patches": [
                    {
                        "region": list(map(float, r)),
                        "friction": float(m),
                        "rolling_resistance": float(c),
                    }
                    for r, m, c in zip(
                        t.patches, t.patch_friction, t.patch_rolling_resistance, strict=True
                    )
                ],
            },
            "options": dict(physics.options),
            **({"mujoco_version": _version("mujoco")} if physics.kind == "mujoco" else {}),
        }
    }


def _version(package: str) -> str | None:
    """The installed version of ``package`` (None when it is not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return None


def metrics_csv(summaries: Mapping[str, Mapping[str, Summary]]) -> str:
    """``controller,metric,mean,std,ci95_low,ci95_high,runs``; one row per pair."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["controller", "metric", "mean", "std", "ci95_low", "ci95_high", "runs"])
    names = metric_names(summaries)
    for ctrl, table in summaries.items():
        for metric in names:
            if metric not in table:
                continue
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


def md_text(text: object) -> str:
    """``text`` safe inside a Markdown table cell or heading: one line (CR/LF become spaces),
    ``\\`` and ``|`` escaped, so a user's label can never add a column, a row or a heading."""
    one_line = " ".join(str(text).replace("\r", "\n").split("\n"))
    return one_line.replace("\\", "\\\\").replace("|", "\\|")


def cell(s: Summary) -> str:
    """A table cell: ``mean ± CI half-width``, the mean alone for one run, n/a when not
    available or not finite (an overflow), ``—`` when undefined (NaN) over the runs."""
    if s.runs == 0 or math.isinf(s.mean):
        return "n/a"
    if math.isnan(s.mean):
        return "—"
    if not math.isfinite(s.ci95_high - s.ci95_low):
        return f"{s.mean:.4g}"
    return f"{s.mean:.4g} ± {(s.ci95_high - s.ci95_low) / 2:.2g}"


def metrics_markdown(
    summaries: Mapping[str, Mapping[str, Summary]], title: str, plant: str | None = None
) -> str:
    """A wide table: metrics as rows, controllers as columns, cells ``mean ± CI half-width``;
    ``plant`` (:func:`plant_line`) is a line above it (a physical plant's runs)."""
    ctrls = list(summaries)
    lines = [f"# {md_text(title)}", "", LABEL, ""]
    if plant is not None:
        lines += [plant, ""]
    lines.append("| metric [unit] | " + " | ".join(md_text(c) for c in ctrls) + " |")
    lines.append("|---|" + "---|" * len(ctrls))
    for metric in metric_names(summaries):
        unit = _UNITS[metric][0]
        cells = [cell(summaries[c][metric]) if metric in summaries[c] else "n/a" for c in ctrls]
        lines.append(f"| {metric} [{unit}] | " + " | ".join(cells) + " |")
    runs = sorted({summaries[c]["diverged_fraction"].runs for c in ctrls})
    lines.append("")
    lines.append(
        f"Runs per controller: {', '.join(str(r) for r in runs)}. `step_time_us` is a "
        "wall-clock timing (machine-dependent) per step and run: the compiled loop, plant "
        "included, without its compile or cache load (the controller calls alone on the numpy "
        "loop)."
    )
    return "\n".join(lines) + "\n"


def metrics_document(summaries: Mapping[str, Mapping[str, Summary]], meta: Mapping) -> dict:
    """The object of ``metrics.json``: the label, ``meta``, the units and every summary (a
    non-finite number is written as null by :func:`~slipbench.io.json_text`)."""
    return {
        "label": LABEL,
        **meta,
        "units": {k: _UNITS[k][0] for k in metric_names(summaries)},
        "controllers": {c: {m: dict(vars(s)) for m, s in t.items()} for c, t in summaries.items()},
    }


def metrics_json(summaries: Mapping[str, Mapping[str, Summary]], meta: Mapping) -> str:
    """``metrics.json``: :func:`metrics_document` as text (null: not finite)."""
    return json_text(metrics_document(summaries, meta), indent=2, sort_keys=False) + "\n"


def per_run_csv(per_run: Mapping[str, Mapping[str, NDArray]]) -> str:
    """``controller,run,<metric>...``: every run's metrics (diverged runs included).

    The bytes of a ``csv.writer`` of :func:`~slipbench.closedloop.traces.format_number`
    cells (tested); :func:`per_run_csv_pieces` is the same text in pieces.
    """
    return "".join(per_run_csv_pieces(per_run))


def per_run_csv_pieces(per_run: Mapping[str, Mapping[str, NDArray]]) -> Iterator[str]:
    """:func:`per_run_csv` in pieces of at most :data:`PIECE_ROWS` rows, for
    :func:`~slipbench.io.write_text`: 700 000 rows (100 000 runs x 7 controllers) are ~140 MB
    of text, which as one string (built in a ``StringIO``, 4 bytes a character) was the peak
    memory of a 100 000-run compare.  One ``%`` format per row (~4x faster than a csv.writer
    row of formatted cells).
    """
    import numpy as np

    names = metric_names(per_run)
    head = io.StringIO()
    csv.writer(head, lineterminator="\n").writerow(["controller", "run", *names])
    yield head.getvalue()
    row = ",".join(["%.10g"] * len(names))  # format_number's format; NaN is "nan" too
    for ctrl, table in per_run.items():
        name = io.StringIO()
        csv.writer(name, lineterminator="").writerow([ctrl])  # quoted as the writer would
        line = name.getvalue().replace("%", "%%") + ",%d," + row + "\n"
        n = len(next(iter(table.values())))
        for start in range(0, n, PIECE_ROWS):
            cut = slice(start, start + PIECE_ROWS)
            values = np.column_stack([np.asarray(table[m][cut], dtype=float) for m in names])
            yield "".join([line % (start + i, *v) for i, v in enumerate(values.tolist())])


#: Rows per piece of :func:`per_run_csv_pieces`.
PIECE_ROWS = 10_000
