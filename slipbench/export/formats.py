"""The export formats and their dispatch: ``c`` (:mod:`.c`), ``ros2`` (:mod:`.ros2`) and
``json`` (:func:`.lawdata.write_json`), and the one check of the export's options."""

from __future__ import annotations

from pathlib import Path

from slipbench.errors import UsageError
from slipbench.export.c import check_precision, check_prefix, write_c
from slipbench.export.lawdata import LawData, write_json
from slipbench.export.ros2 import check_node, write_ros2

__all__ = ["FORMATS", "check_options", "export_law"]

FORMATS = ("c", "ros2", "json")


def check_options(
    fmt: str, *, prefix: str, precision: str, node: str = "slipbench_controller"
) -> None:
    """The export's options, checked before anything is solved or written: ``fmt`` one of
    :data:`FORMATS`, ``prefix`` a C identifier (it names the files and the C symbols),
    ``precision`` a C real type, ``node`` a ROS 2 node name (whatever the format, so a typo is
    never silently ignored).

    Raises
    ------
    UsageError
        Naming the option, what was found and what is allowed.
    """
    if fmt not in FORMATS:
        msg = f"--format {fmt!r}: expected one of {', '.join(FORMATS)}"
        raise UsageError(msg)
    check_precision(precision)
    check_prefix(prefix)
    check_node(node)


def export_law(
    data: LawData,
    out: Path,
    fmt: str,
    *,
    prefix: str = "slipbench",
    precision: str = "double",
    node: str = "slipbench_controller",
) -> list[Path]:
    """Write the export ``fmt`` of ``data`` into the directory ``out``; returns the paths.

    Raises
    ------
    UsageError
        For an option :func:`check_options` refuses.
    """
    check_options(fmt, prefix=prefix, precision=precision, node=node)
    if fmt == "c":
        return write_c(data, out, prefix=prefix, precision=precision)
    if fmt == "ros2":
        return write_ros2(data, out, prefix=prefix, node=node)
    return write_json(data, out, prefix=prefix)
