"""``slipbench regress``: re-run the stored regression cases and report any drift."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli.common import echo


def _table(drifts: list) -> list[str]:
    head = f"{'case':<12} {'quantity':<52} {'stored':>14} {'now':>14} {'rel.change':>11} {'tol':>7}"
    lines = [head, "-" * len(head)]
    for d in drifts:
        lines.append(
            f"{d.case:<12} {d.quantity:<52} {d.stored:>14.8g} {d.now:>14.8g} "
            f"{d.rel_change:>11.3g} {d.tolerance:>7.0e}"
        )
    return lines


def regress(
    configs: Annotated[
        list[Path] | None,
        typer.Argument(help="Configs of the cases to run (default: every case stored in --store)."),
    ] = None,
    store: Annotated[
        Path, typer.Option("--store", help="Directory of the stored <name>.json files.")
    ] = api.REGRESSION_STORE,
    update: Annotated[
        bool,
        typer.Option(
            "--update",
            help="Rewrite the stored files with the current results (and print what changed).",
        ),
    ] = False,
    runs: Annotated[
        int,
        typer.Option(
            "--runs", min=1, help="Runs per case when a case is stored for the first time."
        ),
    ] = api.REGRESSION_RUNS,
) -> None:
    """Re-run synth and a fixed-seed compare per case; compare with the stored results.

    Compares, against <store>/<name>.json, what is the same on every CPU: mu (relative
    1e-6), the status, solver and certificate verdicts; every metric mean per controller
    simulated from the stored gains (relative 1e-9); and the same metrics from freshly solved
    gains at 10x their measured spread across CPUs (the LMI's minimiser is not unique). The
    gains and P themselves are not compared. Exit 1 on drift, with a table of what moved;
    exit 2 for a damaged store, one of another schema, or stored gains that no longer certify.
    """
    all_drifts: list = []
    for case in api.regress(configs, store, update=update, runs=runs):
        now, drifts = case.now, list(case.drifts)
        if update:
            what = (
                "new case"
                if case.stored is None
                else f"{len(drifts)} quantities changed"
                if drifts
                else "no change"
            )
            echo(f"{case.name}: stored {store / (case.name + '.json')} ({what})")
            if drifts:
                echo("\n".join(_table(drifts)))
        else:
            status = "ok" if not drifts else f"DRIFT in {len(drifts)} quantities"
            echo(
                f"{case.name}: mu {now['design']['mu']:.6g}, {len(now['metrics'])} controllers x "
                f"{len(next(iter(now['metrics'].values())))} metrics, {now['runs']} runs, seed "
                f"{now['seed']}: {status}"
            )
        all_drifts += drifts
    if all_drifts and not update:
        echo()
        echo("\n".join(_table(all_drifts)))
        echo(
            f"tolerances: {', '.join(f'{k} {v:g}' for k, v in api.REGRESSION_TOLERANCES.items())} "
            "(see slipbench/upkeep/regression.py); "
            "`slipbench regress --update` accepts the new values"
        )
        raise typer.Exit(1)
