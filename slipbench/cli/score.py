"""``slipbench score``: the metrics of ``compare`` for a recorded run."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer

from slipbench.cli.common import DEFAULT_CONFIG, SetOpt, echo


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
    from slipbench.api import _prepared, _score, obtain_gains, read_log
    from slipbench.closedloop.metrics import METRICS
    from slipbench.config import load_config
    from slipbench.experiments.score import summaries_of
    from slipbench.report.tables import metrics_markdown

    table = read_log(log)  # a bad log fails before any solve
    cfg = load_config(config, set_)
    prep = _prepared(cfg, closed_loop=False)
    certified, note = obtain_gains(prep, gains)
    values = _score(prep, certified, table)
    name = label or log.stem
    if json_out:
        body = {
            "log": str(log),
            "label": name,
            "config": cfg.name,
            "mu": certified.mu,
            "units": {k: u for k, (u, _) in METRICS.items()},
            "metrics": {k: (None if v is None or math.isnan(v) else v) for k, v in values.items()},
        }
        typer.echo(json.dumps(body))
        return
    if note:
        echo(note)
    title = f"{name}: recorded run {log}, scored against {cfg.name} (mu = {certified.mu:.6g})"
    echo(metrics_markdown({name: summaries_of(values)}, title).rstrip())
    missing = [k for k, v in values.items() if v is None]
    echo()
    echo(f"not available from this log: {', '.join(missing) or 'none'}")
