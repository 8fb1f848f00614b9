"""``slipbench init``: write a commented starting config for a robot."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli.common import echo
from slipbench.errors import DesignUncertified, OutputError, UsageError
from slipbench.io import check_output_file, write_text

_NUMBERS = "A robot with no preset: give --wheel-base, --max-wheel-speed and --sample-time"


def _number(flag: str, text: str):
    return Annotated[
        float | None, typer.Option(flag, help=text, rich_help_panel="Your robot's own numbers")
    ]


def _output_file(text: str, force: bool) -> Path:
    """``--out`` as the path of a YAML file to write: not empty, not a directory (--force
    would not help), not an existing file unless ``force``."""
    if not text.strip():
        msg = f"--out {text!r}: give the path of the YAML file to write"
        raise UsageError(msg)
    out = Path(text)
    if out.is_dir():
        msg = f"{out}: is a directory, expected a YAML file to write"
        raise OutputError(msg)
    check_output_file(out)  # a device or a FIFO is never replaced, --force or not
    if out.exists() and not force:
        msg = f"{out}: exists already (give --force to overwrite it)"
        raise OutputError(msg)
    return out


def init(
    out: Annotated[str, typer.Option("--out", help="Where to write the YAML config.")],
    robot: Annotated[
        str | None,
        typer.Option(
            "--robot",
            help=f"Preset: {', '.join(api.presets())} (robot geometry and speed limit from its "
            "public datasheet, its usual controller rate, bounds sized for it). Default: paper.",
            show_default=False,
        ),
    ] = None,
    from_trajectory: Annotated[
        bool,
        typer.Option(
            "--from-trajectory",
            help="Derive design.wheel_speed_ref from the trajectory: v +- b omega / 2 over the "
            "reference, widened by 10 % of its span on each side (at least 0.01 m/s).",
        ),
    ] = False,
    wheel_base: _number(
        "--wheel-base", f"{_NUMBERS}: b, distance between the wheels [m], in [0.001, 100]."
    ) = None,
    max_wheel_speed: _number(
        "--max-wheel-speed",
        "v^M, the largest linear wheel speed of the actuators [m/s], in [0.001, 100].",
    ) = None,
    sample_time: _number(
        "--sample-time", "T_m, the controller's sampling period [s], in [0.0001, 0.5]."
    ) = None,
    max_slip: _number(
        "--max-slip", "i^M, the largest slip the design covers, in [0, 0.99] (default 0.2)."
    ) = None,
    name: Annotated[
        str | None,
        typer.Option(
            "--name",
            help="The config's name (artefact artifacts/<name>.h5; default my_robot).",
            rich_help_panel="Your robot's own numbers",
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")] = False,
) -> None:
    """Write a commented config: every key with its unit, meaning and the paper's value.

    From a preset (--robot), or from a robot's own numbers: the design is derived (user guide,
    docs/guide/robot.md), solved and certified before writing, and the file's header says the
    outcome.
    A derived design that does not certify is still written, with the reason in its header,
    and the command exits 3 (`slipbench synth` on the file prints what makes it certify).
    """
    out = _output_file(out, force)  # before a solve of seconds
    numbers = {"wheel_base": wheel_base, "max_wheel_speed": max_wheel_speed}
    numbers |= {"sample_time": sample_time, "max_slip": max_slip, "name": name}
    result = api.init_config(robot, from_trajectory=from_trajectory, log=echo, **numbers)
    write_text(out, result.text)
    if result.certified is None:
        echo(f"wrote {out} ({api.presets()[result.name]}); next: slipbench synth {out}")
    elif result.certified:
        echo(
            f"wrote {out}: certified, mu = {result.mu:.6g} (rung {result.rung} of the settings "
            f"ladder); next: slipbench synth {out}"
        )
    else:
        msg = (
            f"wrote {out}, but its design did not certify: {result.reason}; `slipbench synth "
            f"{out}` prints the changes that make it certify"
        )
        raise DesignUncertified(msg)
