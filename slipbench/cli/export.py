"""``slipbench export``: the certified law as C99, ROS 2 parameters or JSON."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from slipbench.cli.common import SetOpt, echo
from slipbench.errors import UsageError
from slipbench.export.formats import FORMATS
from slipbench.io import staged_output


def export(
    source: Annotated[
        Path,
        typer.Argument(
            help="A gain artefact (.h5, re-checked on load) or a config (its artefact "
            "artifacts/<name>.h5 is reused, or synthesised first, as compare does)."
        ),
    ],
    fmt: Annotated[
        str, typer.Option("--format", help=f"One of {', '.join(FORMATS)}.", metavar="FORMAT")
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
    parameters; or JSON (slipbench.load_law reads it). Units m, s, rad, m/s; see the README's
    "Deploying the law". Only a design whose certificate passes is exported.
    """
    import slipbench.api as api
    from slipbench.export.formats import check_options, export_law
    from slipbench.export.lawdata import LawData

    check_options(fmt, prefix=prefix, precision=precision)  # before any read, solve or write
    if source.suffix in (".h5", ".hdf5"):
        if set_:
            msg = "--set applies to a config, not to an artefact"
            raise UsageError(msg)
        gains, note = api.load_gains(source), ""
        name = gains.config_name or source.stem
    else:
        cfg = api.load_config(source, set_)
        prep = api.prepare(cfg, closed_loop=False, source=str(source))
        name = cfg.name
        gains = None
    out_dir = out if out is not None else Path("out") / name / f"export-{fmt}"
    with staged_output(out_dir) as stage:
        if gains is None:
            gains, note = api.obtain_gains(prep)
        written = export_law(
            LawData.from_gains(gains), stage, fmt, prefix=prefix, precision=precision, node=node
        )
    if note:
        echo(note)
    echo(f"exported the law of '{gains.config_name}' (mu = {gains.mu:.6g}, certificate passed)")
    for p in written:
        echo(f"  {out_dir / p.name}")
    if fmt == "c":
        echo(f"check it: make -C {out_dir} test")
