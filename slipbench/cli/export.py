"""``slipbench export``: the certified law as C99, ROS 2 parameters or JSON."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli.common import SetOpt, echo


def export(
    source: Annotated[
        Path,
        typer.Argument(
            help="A gain artefact (.h5, re-checked on load) or a config (its artefact "
            "artifacts/<name>.h5 is reused, or synthesised first, as compare does)."
        ),
    ],
    fmt: Annotated[
        str,
        typer.Option("--format", help=f"One of {', '.join(api.EXPORT_FORMATS)}.", metavar="FORMAT"),
    ] = "c",
    out: Annotated[Path | None, typer.Option("--out", help="Output directory.")] = None,
    precision: Annotated[
        str, typer.Option("--precision", help="C real type: double or float.")
    ] = "double",
    prefix: Annotated[
        str, typer.Option("--prefix", help="File and C symbol prefix (a C identifier).")
    ] = "slipbench",
    node: Annotated[
        str, typer.Option("--node", help="ROS 2 node name of the parameters file.")
    ] = "slipbench_controller",
    set_: SetOpt = None,
) -> None:
    """Export the certified law (42)-(44): C99 with a Makefile, CMake and test vectors; ROS 2
    parameters; or JSON (slipbench.load_law reads it). Units m, s, rad, m/s; see
    docs/guide/export.md. Only a design whose certificate passes is exported. A config whose
    simulation.estimator is ekf or interval gets that estimator beside the law, in the same
    format (docs/guide/estimators.md, "On the robot").
    """
    result = api.export_law(
        source, out, fmt, precision=precision, prefix=prefix, node=node, overrides=set_
    )
    gains, note, out_dir = result.gains, result.note, result.out_dir
    if note:
        echo(note)
    echo(f"exported the law of '{gains.config_name}' (mu = {gains.mu:.6g}, certificate passed)")
    for p in result.files:
        echo(f"  {p}")
    if fmt == "c":
        echo(f"check it: make -C {out_dir} test")
