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

from slipbench.closedloop.metrics import METRICS, Summary
from slipbench.closedloop.traces import format_number as _num
from slipbench.io import json_text

__all__ = [
    "LABEL",
    "cell",
    "json_text",
    "md_text",
    "metrics_csv",
    "metrics_document",
    "metrics_json",
    "metrics_markdown",
    "per_run_csv",
    "per_run_csv_pieces",
]

LABEL = (
    "Simulation estimates (not certified): mean over the runs that did not diverge, with the 95 % "
    "t-interval of the mean; same noise per run for every controller."
)


def metrics_csv(summaries: Mapping[str, Mapping[str, Summary]]) -> str:
    """``controller,metric,mean,std,ci95_low,ci95_high,runs``; one row per pair."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["controller", "metric", "mean", "std", "ci95_low", "ci95_high", "runs"])
    for ctrl, table in summaries.items():
        for metric in METRICS:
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


def metrics_markdown(summaries: Mapping[str, Mapping[str, Summary]], title: str) -> str:
    """A wide table: metrics as rows, controllers as columns, cells ``mean ± CI half-width``."""
    ctrls = list(summaries)
    lines = [f"# {md_text(title)}", "", LABEL, ""]
    lines.append("| metric [unit] | " + " | ".join(md_text(c) for c in ctrls) + " |")
    lines.append("|---|" + "---|" * len(ctrls))
    for metric, (unit, _) in METRICS.items():
        cells = [cell(summaries[c][metric]) for c in ctrls]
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
        "units": {k: u for k, (u, _) in METRICS.items()},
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

    head = io.StringIO()
    csv.writer(head, lineterminator="\n").writerow(["controller", "run", *METRICS])
    yield head.getvalue()
    row = ",".join(["%.10g"] * len(METRICS))  # format_number's format; NaN is "nan" too
    for ctrl, table in per_run.items():
        name = io.StringIO()
        csv.writer(name, lineterminator="").writerow([ctrl])  # quoted as the writer would
        line = name.getvalue().replace("%", "%%") + ",%d," + row + "\n"
        n = len(next(iter(table.values())))
        for start in range(0, n, PIECE_ROWS):
            cut = slice(start, start + PIECE_ROWS)
            values = np.column_stack([np.asarray(table[m][cut], dtype=float) for m in METRICS])
            yield "".join([line % (start + i, *v) for i, v in enumerate(values.tolist())])


#: Rows per piece of :func:`per_run_csv_pieces`.
PIECE_ROWS = 10_000
