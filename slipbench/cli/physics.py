"""``slipbench physics``: the physics study (terrains x controllers x plants, per design)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli import common
from slipbench.cli.common import DEFAULT_CONFIG, ConfigArg, JsonOpt, SeedOpt, SetOpt, echo
from slipbench.io import json_text

#: ``--runs`` absent: one run per cell, a look at the matrix within two minutes (``make
#: physics``, the study of the user guide, runs 10 on every terrain).
DEFAULT_RUNS = 1


def physics(
    config: ConfigArg = DEFAULT_CONFIG,
    terrains: Annotated[
        str | None,
        typer.Option(
            "--terrains",
            help="Comma-separated terrains, or all (default: "
            + ",".join(api.PHYSICS_DEFAULT_TERRAINS)
            + "): "
            + "; ".join(f"{k} ({v})" for k, v in api.PHYSICS_TERRAINS.items())
            + ".",
        ),
    ] = None,
    plants: Annotated[
        str | None,
        typer.Option(
            "--plants",
            help=f"Comma-separated plants of {', '.join(api.PHYSICS_PLANTS)} (default: all; "
            "mujoco needs pip install 'slipbench[physics]').",
        ),
    ] = None,
    controllers: Annotated[
        str | None,
        typer.Option(
            "--controllers",
            help=f"Comma-separated subset of {', '.join(api.controller_names())} (default: the "
            "config's controllers section).",
        ),
    ] = None,
    design_slip: Annotated[
        list[str] | None,
        typer.Option(
            "--design-slip",
            help="A design range lo,hi of design.slip to study (repeatable; default: the "
            "config's and, when it excludes 0, the range containing 0 checked for this design: "
            "0,0.25 for the paper's).",
            metavar="LO,HI",
        ),
    ] = None,
    runs: Annotated[
        int,
        typer.Option("--runs", min=1, max=100_000, help="Monte Carlo runs per cell."),
    ] = DEFAULT_RUNS,
    seed: SeedOpt = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Output directory (default: out/<name>/physics)."),
    ] = None,
    json_out: JsonOpt = False,
    set_: SetOpt = None,
) -> None:
    """What of the paper survives physics: every design x plant x terrain x controller on the
    same noisy runs (the kinematic plant, the traction-limited plant and the MuJoCo robot).

    Each design is solved in memory (nothing is written to artifacts/). Writes physics.md (one
    table per design and metric, traction against MuJoCo, the warnings), physics.csv and
    physics.json to --out; prints the rms_e_y tables. Simulation estimates, not certified
    bounds; minutes per 10 runs with MuJoCo (docs/guide/physics-verdict.md).
    """
    common.QUIET_STDOUT = json_out
    cfg = api.load_config(config, set_)
    out_dir = out if out is not None else Path("out") / cfg.name / "physics"
    study = api.physics(
        cfg,
        terrains=terrains,
        plants=plants,
        controllers=common.controller_list(controllers),
        designs=design_slip or None,
        mc=api.MonteCarlo.of(cfg, runs, seed),
        out=out_dir,
        log=lambda line: typer.echo(f"slipbench: {line}", err=True),
        command=common.command_line(),
    )
    common.warn(*study.warnings())
    common.warn(*(f"{k} left out: {why}" for k, why in study.left_out.items()))
    echo(study.table("rms_e_y").rstrip())
    echo()
    echo(f"{len(study.cells)} cells x {study.runs} runs in {study.elapsed_s:.1f} s")
    echo(f"tables: {out_dir / 'physics.md'}, physics.csv, physics.json")
    if json_out:
        typer.echo(json_text({**study.to_json(), "out": str(out_dir)}))
