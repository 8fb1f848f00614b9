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

import array
import math
import os
import re
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from slipbench.design.model import wheels_from_v_omega
from slipbench.errors import ConfigError

__all__ = [
    "MAX_BYTES",
    "MAX_COORDINATE",
    "MAX_PATH_ROWS",
    "MAX_ROWS",
    "MIN_ROWS",
    "Table",
    "check_coordinates",
    "check_finite",
    "max_rows",
    "parse_table",
    "read_table",
    "reference_columns",
    "reference_from_table",
    "span",
]

MIN_ROWS = 4
#: The most data rows a recorded file may have (``SLIPBENCH_MAX_CSV_ROWS`` raises it): 10^6
#: rows are a day at 10 Hz and take ~60 MB once parsed.
MAX_ROWS = 1_000_000
#: The largest recorded file read (``SLIPBENCH_MAX_CSV_BYTES`` raises it) [bytes].
MAX_BYTES = 128 * 2**20
#: The most rows of a path ``t,x,y`` (``SLIPBENCH_MAX_PATH_ROWS`` raises it): its smoothing
#: spline takes a few ms per row (~15 s at the bound); resample a longer path.
MAX_PATH_ROWS = 5_000
#: The largest coordinate of a recorded path [m] (a million km): beyond it a file is not in
#: metres, and the squares of its smoothing spline would overflow (at about 1e154).
MAX_COORDINATE = 1e9
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.\[\] -]{0,63}")


@dataclass(frozen=True, eq=False)
class Table:
    """Columns of a CSV file by name (each (n,) float array), and where it came from.

    ``lines`` numbers the rows for messages: file lines (1-based), or, for a table read from
    a bag (:mod:`slipbench.bags.read`), its messages (``row_name`` "message" or
    "pose"); ``notes``: what reading it had to assume, one line each, for the caller to print.
    """

    source: str
    columns: dict[str, NDArray]
    lines: NDArray  # file line number (1-based) of each row
    row_name: str = "line"
    notes: tuple[str, ...] = ()

    @property
    def rows(self) -> int:
        return int(self.lines.size)

    def has(self, *names: str) -> bool:
        return all(n in self.columns for n in names)


def _bound(name: str, default: int) -> int:
    """A size bound: ``default``, or the environment variable ``name`` (a positive integer)."""
    raw = os.environ.get(name, "")
    return int(raw) if raw.isascii() and raw.isdigit() and int(raw) > 0 else default


def max_rows() -> int:
    """:data:`MAX_ROWS`, or ``SLIPBENCH_MAX_CSV_ROWS``."""
    return _bound("SLIPBENCH_MAX_CSV_ROWS", MAX_ROWS)


def _clip(text: str, limit: int = 200) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _describe_header(header: list[str]) -> str:
    """The header as an error line may quote it: column names only (a first line that is not a
    list of names, e.g. of a file that is not CSV, is not echoed), at most a few of them."""
    if not all(_NAME.fullmatch(c) for c in header):
        return "a first line that is not a header of column names"
    shown = ",".join(header[:12]) + (f",... ({len(header)} columns)" if len(header) > 12 else "")
    return f"the header {_clip(shown)}"


def _header(cells: list[str], no: int, source: str, required: tuple[str, ...]) -> list[str]:
    if len(set(cells)) != len(cells):
        seen: set[str] = set()
        dup = next(c for c in cells if c in seen or seen.add(c))
        msg = f"{source}: line {no}: column {_clip(repr(dup))} appears twice in the header"
        raise ConfigError(msg)
    missing = [c for c in required if c not in cells]
    if missing:
        msg = (
            f"{source}: line {no}: missing column(s) {', '.join(missing)} in "
            f"{_describe_header(cells)} (a header row is required)"
        )
        raise ConfigError(msg)
    return cells


def parse_table(
    text: str | Iterable[str], source: str, required: tuple[str, ...] = ("t",)
) -> Table:
    """Parse CSV ``text`` (a string, or an iterable of lines read as they come; see the module
    docstring); ``source`` names it in errors.  At most :func:`max_rows` data rows are read;
    the values are stored as they are parsed (8 bytes each).
    """
    lines_in = text.splitlines() if isinstance(text, str) else text
    limit = max_rows()
    header: list[str] | None = None
    values = array.array("d")
    lines = array.array("q")
    for no, raw in enumerate(lines_in, start=1):
        if no == 1:
            raw = raw.removeprefix("\ufeff")
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            header = _header(cells, no, source, required)
            continue
        if len(cells) != len(header):
            msg = f"{source}: line {no}: {len(cells)} values, the header has {len(header)}"
            raise ConfigError(msg)
        if len(lines) >= limit:
            msg = (
                f"{source}: more than {limit} data rows (the bound of a recorded file; "
                "resample it, or raise SLIPBENCH_MAX_CSV_ROWS)"
            )
            raise ConfigError(msg)
        for name, cell in zip(header, cells, strict=True):
            try:
                if not cell.isascii():
                    raise ValueError
                v = float(cell)
            except ValueError:
                digits = "" if cell.isascii() else " in ASCII digits"
                msg = (
                    f"{source}: line {no}: column {_clip(name, 60)}: expected a number{digits}, "
                    f"found {_clip(repr(cell), 60)}"
                )
                raise ConfigError(msg) from None
            if not math.isfinite(v) and name in required:
                msg = f"{source}: line {no}: column {name}: non-finite value {cell}"
                raise ConfigError(msg)
            values.append(v)
        lines.append(no)
    if header is None:
        msg = f"{source}: empty file (a header row and at least {MIN_ROWS} rows are required)"
        raise ConfigError(msg)
    if len(lines) < MIN_ROWS:
        msg = f"{source}: {len(lines)} data rows, at least {MIN_ROWS} are required"
        raise ConfigError(msg)
    data = np.frombuffer(values, dtype=float).reshape(len(lines), len(header))
    line_no = np.frombuffer(lines, dtype=np.int64)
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
    columns = {name: data[:, i].copy() for i, name in enumerate(header)}
    return Table(source, columns, line_no.copy())


def read_table(path: Path | str, required: tuple[str, ...] = ("t",)) -> Table:
    """Read and parse a CSV file (one-line errors for a missing, special or unreadable file,
    or one larger than :data:`MAX_BYTES`; the file is read line by line).

    A file read again unchanged (same size and modification time) is parsed once: a recorded
    reference is asked for its duration and for its samples.
    """
    from slipbench.io import require_file

    path = Path(path)
    require_file(path, ConfigError, missing="file not found", kind="a CSV file")
    st = path.stat()
    limit = _bound("SLIPBENCH_MAX_CSV_BYTES", MAX_BYTES)
    if st.st_size > limit:
        msg = (
            f"{path}: {st.st_size / 2**20:.0f} MiB, larger than the bound of a recorded file "
            f"({limit / 2**20:.0f} MiB; resample it, or raise SLIPBENCH_MAX_CSV_BYTES)"
        )
        raise ConfigError(msg)
    return _read_cached(str(path), st.st_mtime_ns, st.st_size, tuple(required))


@lru_cache(maxsize=16)
def _read_cached(path: str, mtime_ns: int, size: int, required: tuple[str, ...]) -> Table:
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            table = parse_table(f, path, required)
    except (OSError, UnicodeDecodeError) as exc:
        msg = f"{path}: cannot be read as UTF-8 text ({_clip(str(exc), 120)})"
        raise ConfigError(msg) from exc
    for column in table.columns.values():
        column.setflags(write=False)  # shared between callers
    return table


def reference_columns(table: Table) -> str:
    """``"wheels"`` or ``"path"``: which reference the table holds (wheels when both)."""
    if table.has("v_r_ref", "v_l_ref"):
        return "wheels"
    if table.has("x", "y"):
        return "path"
    found = _describe_header(list(table.columns)).removeprefix("the header ")
    msg = (
        f"{table.source}: header: missing columns: expected t,v_r_ref,v_l_ref (wheel speeds) "
        f"or t,x,y (a path), found {found}"
    )
    raise ConfigError(msg)


def check_finite(table: Table, names: tuple[str, ...]) -> None:
    for name in names:
        bad = np.flatnonzero(~np.isfinite(table.columns[name]))
        if bad.size:
            k = int(bad[0])
            msg = (
                f"{table.source}: {table.row_name} {table.lines[k]}: column {name}: "
                "non-finite value"
            )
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
    check_coordinates(table)
    limit = _bound("SLIPBENCH_MAX_PATH_ROWS", MAX_PATH_ROWS)
    if table.rows > limit:
        msg = (
            f"{table.source}: {table.rows} rows of a path t,x,y, more than {limit} (its smoothing "
            "spline takes a few ms per row): resample the path, give wheel speeds "
            "t,v_r_ref,v_l_ref, or raise SLIPBENCH_MAX_PATH_ROWS"
        )
        raise ConfigError(msg)
    from scipy.interpolate import make_smoothing_spline

    try:
        with np.errstate(all="ignore"):  # a failure is reported below, in one line
            sx = make_smoothing_spline(tt, table.columns["x"])
            sy = make_smoothing_spline(tt, table.columns["y"])
            dx, dy = sx.derivative(1)(t), sy.derivative(1)(t)
            ddx, ddy = sx.derivative(2)(t), sy.derivative(2)(t)
            v = np.hypot(dx, dy)
            omega = np.where(v > 0, (dx * ddy - dy * ddx) / (v * v), 0.0)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        msg = f"{table.source}: the path t,x,y cannot be smoothed into a reference: {_clip(text)}"
        raise ConfigError(msg) from None
    if not (np.isfinite(v).all() and np.isfinite(omega).all()):
        msg = (
            f"{table.source}: the path t,x,y gives non-finite reference speeds (its times too "
            "close for its coordinates?)"
        )
        raise ConfigError(msg)
    return wheels_from_v_omega(v, omega, wheel_base)


def check_coordinates(table: Table, names: tuple[str, str] = ("x", "y")) -> None:
    """Refuse the first row whose coordinate is beyond :data:`MAX_COORDINATE` [m]."""
    x, y = (np.asarray(table.columns[n], dtype=float) for n in names)
    bad = np.flatnonzero((np.abs(x) > MAX_COORDINATE) | (np.abs(y) > MAX_COORDINATE))
    if bad.size:
        k = int(bad[0])
        msg = (
            f"{table.source}: {table.row_name} {table.lines[k]}: position ({x[k]:g}, {y[k]:g}) "
            f"m beyond +-{MAX_COORDINATE:g} m: not a path in metres (its smoothing spline "
            "would overflow)"
        )
        raise ConfigError(msg)


def span(table: Table) -> float:
    """The time the table covers [s]."""
    t = table.columns["t"]
    return float(t[-1] - t[0])
