"""The export formats and their dispatch: ``c`` (:mod:`.c`), ``ros2`` (:mod:`.ros2`) and
``json`` (:func:`.lawdata.write_json`), each of the law and, when one is given, of the slip
estimator beside it (:mod:`.estimator_c`, :func:`.ros2.write_estimator_ros2`,
:func:`.estimatordata.write_estimator_json`); and the one check of the export's options."""

from __future__ import annotations

from pathlib import Path

from slipbench.errors import UsageError
from slipbench.export.c import check_precision, check_prefix, write_c
from slipbench.export.estimator_c import write_estimator_c
from slipbench.export.estimatordata import EstimatorData, write_estimator_json
from slipbench.export.lawdata import LawData, write_json
from slipbench.export.ros2 import check_node, write_estimator_ros2, write_ros2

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
    estimator: EstimatorData | None = None,
) -> list[Path]:
    """Write the export ``fmt`` of ``data`` into the directory ``out``; returns the paths.

    With ``estimator`` (an ``ekf`` or ``interval`` estimator's parameters and sensors), its
    export in the same format goes beside the law's: ``<prefix>_estimator.h`` / ``.c``, its
    test vectors and test program (built and run by the law's Makefile and CMake),
    ``<prefix>_estimator_params.yaml`` (node ``node``) or ``<prefix>_estimator.json``.

    Raises
    ------
    UsageError
        For an option :func:`check_options` refuses, or an estimator of another sample time
        or wheel base than the law's.
    """
    check_options(fmt, prefix=prefix, precision=precision, node=node)
    if estimator is not None:
        estimator.check_law(data.sample_time, data.wheel_base)
    if fmt == "c":
        files = write_c(data, out, prefix=prefix, precision=precision, estimator=bool(estimator))
        if estimator is not None:
            files += write_estimator_c(estimator, data, out, prefix=prefix, precision=precision)
        return files
    if fmt == "ros2":
        files = write_ros2(data, out, prefix=prefix, node=node)
        if estimator is not None:
            files += write_estimator_ros2(estimator, data, out, prefix=prefix, node=node)
        return files
    files = write_json(data, out, prefix=prefix)
    if estimator is not None:
        files += write_estimator_json(estimator, _estimator_provenance(data), out, prefix=prefix)
    return files


def _estimator_provenance(data: LawData) -> dict:
    """What the estimator's JSON says of the law it was exported with."""
    p = data.provenance
    keys = ("config_name", "config_sha256", "data_sha256", "slipbench_version", "created_utc")
    return {k: p[k] for k in keys}
