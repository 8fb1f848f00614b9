"""Results that the public API returns for a sweep and an export (frozen; they write files
only when asked).  :class:`~slipbench.experiments.compare.CompareResult` and
:class:`~slipbench.experiments.score.ScoreResult` live beside the code that computes them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from slipbench.config import Config
from slipbench.design.gains import CertifiedGains

__all__ = ["ExportResult", "SweepResult", "write_report"]


@dataclass(frozen=True, eq=False)
class SweepResult:
    """The table of a design-space sweep: one ``slipbench.experiments.sweep.SweepPoint``
    per grid point (first axis slowest).

    Attributes
    ----------
    axes : tuple of Axis
        The grid axes (``.key``, ``.values``).
    points : tuple of tuple
        The values of every point, in the order of ``results``.
    results : tuple of SweepPoint
        ``.status`` (a ``slipbench.experiments.sweep.PointStatus``), ``.mu``, ``.reason``,
        ``.certificate``, ``.metrics``.
    base : Config or None
        The base experiment (for report.html).
    """

    axes: tuple
    points: tuple[tuple, ...]
    results: tuple
    base: Config | None = None

    def to_csv(self) -> str:
        """``sweep.csv`` (see docs/guide/sweeps.md)."""
        from slipbench.experiments.sweep import rows_to_csv

        return rows_to_csv(self.axes, self.points, self.results)

    def labels(self) -> list[str]:
        """``key=value, ...`` of every point."""
        return [
            ", ".join(f"{a.key}={a.label(v)}" for a, v in zip(self.axes, values, strict=True))
            for values in self.points
        ]

    def _repr_markdown_(self) -> str:
        lines = ["| point | status | mu | reason |", "|---|---|---|---|"]
        for label, r in zip(self.labels(), self.results, strict=True):
            mu = "" if r.mu is None or r.status != "certified" else f"{r.mu:.6g}"
            lines.append(f"| {label} | {r.status.value} | {mu} | {r.reason} |")
        return "\n".join(lines) + "\n"

    def write(
        self, out_dir: Path | str, *, metric: str = "mu", report: str | None = None
    ) -> list[Path]:
        """Write sweep.csv, sweep.parquet (when pyarrow is installed), the figures,
        verdict.md and (with ``report``, the command line it records) report.html, each
        atomically (``slipbench.experiments.sweep.write_sweep``)."""
        from slipbench.experiments.sweep import write_sweep

        written = write_sweep(Path(out_dir), self.axes, self.points, self.results, metric)
        if report is not None:
            figures = [p for p in written if p.suffix == ".png"]
            written.append(self.write_report(out_dir, figures, report))
        return written

    def write_report(self, out_dir: Path | str, figures=(), command: str = "") -> Path:
        """Write ``report.html`` (one self-contained file, with ``figures`` inlined and the
        ``command`` that made it) into ``out_dir``; returns its path."""
        from slipbench.io import write_text
        from slipbench.report.html import sweep_report

        page = sweep_report(self, self.base, list(figures), command)
        return write_text(Path(out_dir) / "report.html", page)

    def verdicts(self):
        """Does a certified design beat [13] and the LTV law with slip compensation on lateral
        error at equal or better smoothness? (see
        ``slipbench.experiments.sweep.tuning_verdicts``; empty unless the sweep compared
        them)."""
        from slipbench.experiments.sweep import tuning_verdicts

        return tuning_verdicts(self.labels(), self.results)


@dataclass(frozen=True, eq=False)
class ExportResult:
    """What :func:`slipbench.api.export_law` wrote.

    Attributes
    ----------
    gains : CertifiedGains
        The exported design (its certificate passed).
    note : str
        How the gains were obtained when they were synthesised first (else empty).
    out_dir : Path
        The output directory.
    files : tuple of Path
        The files written, inside ``out_dir``.
    """

    gains: CertifiedGains
    note: str
    out_dir: Path
    files: tuple[Path, ...]


def write_report(result, out_dir: Path | str, figures=(), command: str = "") -> Path:
    """Write ``report.html`` (one self-contained file, with ``figures`` inlined and the
    ``command`` that made it) of a :class:`~slipbench.CompareResult`, :class:`SweepResult` or
    :class:`~slipbench.MarginsResult` into ``out_dir``: its ``.write_report(out_dir, figures,
    command)``; returns the path.  ``result.write(out_dir, report=command)`` writes it together
    with the result's other files.

    Examples
    --------
    >>> import slipbench
    >>> res = slipbench.compare("configs/paper.yaml", runs=2, controllers=["canudas"])
    >>> slipbench.write_report(res, "out/doc-report").name
    'report.html'
    """
    return result.write_report(out_dir, figures, command)
