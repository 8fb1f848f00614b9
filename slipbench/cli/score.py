"""``slipbench score``: the metrics of ``compare`` for a recorded run."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli.common import DEFAULT_CONFIG, SetOpt, echo
from slipbench.io import json_text


def score(
    log: Annotated[
        Path,
        typer.Argument(
            help="The log: a CSV in the trace.csv layout with at least t [s], x, y [m], theta "
            "[rad], x_ref, y_ref, theta_ref (v_r, v_l, u1, u2, v_r_cmd, v_l_cmd optional).",
            show_default=False,
        ),
    ],
    config: Annotated[
        Path,
        typer.Option(
            "--config",
            help="Config giving the state box, v^M, the divergence limit and the design "
            "(its artefact's ellipsoid).",
        ),
    ] = DEFAULT_CONFIG,
    label: Annotated[
        str | None, typer.Option("--label", help="Column name (default: the file's stem).")
    ] = None,
    gains: Annotated[
        Path | None, typer.Option("--gains", help="Use this artefact for the ellipsoid.")
    ] = None,
    json_out: Annotated[
        bool, typer.Option("--json", help="Print the metrics as one JSON object on stdout.")
    ] = False,
    set_: SetOpt = None,
) -> None:
    """Score a recorded run with the metrics of compare (errors in m and rad).

    The true error is recomputed from the logged poses by (6); metrics whose columns are
    missing, or that a log cannot tell (slip_clip_fraction, step_time_us), are n/a, never 0.
    """
    cfg = api.load_config(config, set_)
    result = api.score(log, cfg, gains, label=label)  # a bad log fails before any solve
    for warning in result.warnings:
        typer.echo(f"slipbench: warning: {warning}", err=True)
    if json_out:
        typer.echo(json_text(result.to_json()))
        return
    if result.note:
        echo(result.note)
    echo(result.table().rstrip())
    echo()
    echo(f"not available from this log: {', '.join(result.missing) or 'none'}")
