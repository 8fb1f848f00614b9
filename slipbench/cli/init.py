"""``slipbench init``: write a commented starting config for a robot."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli.common import echo
from slipbench.errors import OutputError, UsageError
from slipbench.io import write_text


def init(
    out: Annotated[Path, typer.Option("--out", help="Where to write the YAML config.")],
    robot: Annotated[
        str,
        typer.Option(
            "--robot",
            help=f"Preset: {', '.join(api.presets())} (robot geometry and speed limit from its "
            "public datasheet, its usual controller rate, bounds sized for it).",
        ),
    ] = "paper",
    from_trajectory: Annotated[
        bool,
        typer.Option(
            "--from-trajectory",
            help="Derive design.wheel_speed_ref from the trajectory: v +- b omega / 2 over the "
            "reference, widened by 10 % of its span on each side (at least 0.01 m/s).",
        ),
    ] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")] = False,
) -> None:
    """Write a commented config: every key with its unit, meaning and the paper's value."""
    presets = api.presets()
    if robot not in presets:
        msg = f"--robot {robot!r}: expected one of {', '.join(presets)}"
        raise UsageError(msg)
    if out.exists() and not force:
        msg = f"{out}: exists already (give --force to overwrite it)"
        raise OutputError(msg)
    write_text(out, api.init_config(robot, from_trajectory=from_trajectory))
    echo(f"wrote {out} ({presets[robot]}); next: slipbench synth {out}")
