"""Results that the public API returns for a sweep and an export (frozen; they write files
only when asked).  :class:`~slipbench.experiments.compare.CompareResult` and
:class:`~slipbench.experiments.score.ScoreResult` live beside the code that computes them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from slipbench.config import Config
from slipbench.design.gains import CertifiedGains

__all__ = ["ExportResult", "SweepResult"]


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

    def write(self, out_dir: Path | str, *, metric: str = "mu") -> list[Path]:
        """Write sweep.csv, sweep.parquet (when pyarrow is installed), the figures and
        verdict.md, each atomically (``slipbench.experiments.sweep.write_sweep``)."""
        from slipbench.experiments.sweep import write_sweep

        return write_sweep(Path(out_dir), self.axes, self.points, self.results, metric)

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
