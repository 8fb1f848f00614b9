"""Recorded references and logs: plain CSV tables with a header row.

Two uses share one reader (:func:`parse_table`): a *reference* for ``trajectory.kind: csv``
(columns ``t,v_r_ref,v_l_ref`` or ``t,x,y``) and a *log* of a run for ``slipbench score``
(the ``trace.csv`` layout).  Rules for both: the first non-comment line is the header, ``#``
starts a comment (whole line or trailing), blank lines are skipped, extra columns are ignored,
every value must be a finite number and the time must strictly increase; there must be at least
:data:`MIN_ROWS` rows.  Every problem is a :class:`~slipbench.errors.ConfigError` naming the
file, the line and the problem.

The reference of a path ``t,x,y`` is a smoothing spline per coordinate
(:func:`scipy.interpolate.make_smoothing_spline`, its smoothing chosen by generalised
cross-validation), differentiated: speed ``v = |p'|``, heading ``atan2(y', x')``, turn rate
``omega = (x' y'' - y' x'') / v^2``; the wheel speeds follow by the inverse kinematics.  The
reference robot is then integrated from the origin with heading 0 like every other reference:
the path's shape is kept, not its frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from slipbench.design.model import wheels_from_v_omega
from slipbench.errors import ConfigError

__all__ = [
    "MIN_ROWS",
    "Table",
    "check_finite",
    "parse_table",
    "read_table",
    "reference_columns",
    "reference_from_table",
    "span",
]

MIN_ROWS = 4


@dataclass(frozen=True, eq=False)
class Table:
    """Columns of a CSV file by name (each (n,) float array), and where it came from."""

    source: str
    columns: dict[str, NDArray]
    lines: NDArray  # file line number (1-based) of each row

    @property
    def rows(self) -> int:
        return int(self.lines.size)

    def has(self, *names: str) -> bool:
        return all(n in self.columns for n in names)


def parse_table(text: str, source: str, required: tuple[str, ...] = ("t",)) -> Table:
    """Parse CSV ``text`` (see the module docstring); ``source`` names it in errors."""
    header: list[str] | None = None
    values: list[list[float]] = []
    lines: list[int] = []
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            header = cells
            if len(set(header)) != len(header):
                dup = next(c for c in header if header.count(c) > 1)
                msg = f"{source}: line {no}: column {dup!r} appears twice in the header"
                raise ConfigError(msg)
            missing = [c for c in required if c not in header]
            if missing:
                msg = (
                    f"{source}: line {no}: missing column(s) {', '.join(missing)} in the header "
                    f"{','.join(header)} (a header row is required)"
                )
                raise ConfigError(msg)
            continue
        if len(cells) != len(header):
            msg = f"{source}: line {no}: {len(cells)} values, the header has {len(header)}"
            raise ConfigError(msg)
        row = []
        for name, cell in zip(header, cells, strict=True):
            try:
                v = float(cell)
            except ValueError:
                msg = f"{source}: line {no}: column {name}: expected a number, found {cell!r}"
                raise ConfigError(msg) from None
            if not math.isfinite(v) and name in required:
                msg = f"{source}: line {no}: column {name}: non-finite value {cell}"
                raise ConfigError(msg)
            row.append(v)
        values.append(row)
        lines.append(no)
    if header is None:
        msg = f"{source}: empty file (a header row and at least {MIN_ROWS} rows are required)"
        raise ConfigError(msg)
    if len(values) < MIN_ROWS:
        msg = f"{source}: {len(values)} data rows, at least {MIN_ROWS} are required"
        raise ConfigError(msg)
    data = np.array(values, dtype=float)
    line_no = np.array(lines)
    t = data[:, header.index("t")]
    steps = np.diff(t)
    bad = np.flatnonzero(~(steps > 0))
    if bad.size:
        k = int(bad[0]) + 1
        what = "duplicated" if steps[k - 1] == 0 else "decreasing"
        msg = (
            f"{source}: line {line_no[k]}: time {t[k]:g} s is not after the previous "
            f"{t[k - 1]:g} s ({what} time)"
        )
        raise ConfigError(msg)
    columns = {name: data[:, i] for i, name in enumerate(header)}
    return Table(source, columns, line_no)


def read_table(path: Path | str, required: tuple[str, ...] = ("t",)) -> Table:
    """Read and parse a CSV file (one-line errors for a missing or unreadable file).

    A file read again unchanged (same size and modification time) is parsed once: a recorded
    reference is asked for its duration and for its samples.
    """
    from slipbench.io import require_file

    path = Path(path)
    require_file(path, ConfigError, missing="file not found", kind="a CSV file")
    st = path.stat()
    return _read_cached(str(path), st.st_mtime_ns, st.st_size, tuple(required))


@lru_cache(maxsize=16)
def _read_cached(path: str, mtime_ns: int, size: int, required: tuple[str, ...]) -> Table:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        msg = f"{path}: cannot be read as UTF-8 text ({exc})"
        raise ConfigError(msg) from exc
    table = parse_table(text, path, required)
    for column in table.columns.values():
        column.setflags(write=False)  # shared between callers
    return table


def reference_columns(table: Table) -> str:
    """``"wheels"`` or ``"path"``: which reference the table holds (wheels when both)."""
    if table.has("v_r_ref", "v_l_ref"):
        return "wheels"
    if table.has("x", "y"):
        return "path"
    have = ",".join(table.columns)
    msg = (
        f"{table.source}: header: missing columns: expected t,v_r_ref,v_l_ref (wheel speeds) "
        f"or t,x,y (a path), found {have}"
    )
    raise ConfigError(msg)


def check_finite(table: Table, names: tuple[str, ...]) -> None:
    for name in names:
        bad = np.flatnonzero(~np.isfinite(table.columns[name]))
        if bad.size:
            k = int(bad[0])
            msg = f"{table.source}: line {table.lines[k]}: column {name}: non-finite value"
            raise ConfigError(msg)


def reference_from_table(table: Table, t: NDArray, wheel_base: float) -> NDArray:
    """Reference wheel speeds (N, 2) [m/s] at the times ``t`` (relative to the first row).

    Wheel-speed columns are interpolated linearly; a path is smoothed and differentiated
    (module docstring).
    """
    t0 = table.columns["t"][0]
    tt = table.columns["t"] - t0
    if reference_columns(table) == "wheels":
        check_finite(table, ("v_r_ref", "v_l_ref"))
        return np.stack(
            [np.interp(t, tt, table.columns[c]) for c in ("v_r_ref", "v_l_ref")], axis=-1
        )
    check_finite(table, ("x", "y"))
    from scipy.interpolate import make_smoothing_spline

    sx = make_smoothing_spline(tt, table.columns["x"])
    sy = make_smoothing_spline(tt, table.columns["y"])
    dx, dy = sx.derivative(1)(t), sy.derivative(1)(t)
    ddx, ddy = sx.derivative(2)(t), sy.derivative(2)(t)
    v = np.hypot(dx, dy)
    with np.errstate(invalid="ignore", divide="ignore"):
        omega = np.where(v > 0, (dx * ddy - dy * ddx) / (v * v), 0.0)
    return wheels_from_v_omega(v, omega, wheel_base)


def span(table: Table) -> float:
    """The time the table covers [s]."""
    t = table.columns["t"]
    return float(t[-1] - t[0])
