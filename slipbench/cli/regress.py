"""``slipbench regress``: re-run the stored regression cases and report any drift."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from slipbench.cli.common import echo
from slipbench.config.schema import load_config
from slipbench.errors import ArtifactError, UsageError
from slipbench.experiments.regression import SCHEMA, TOLERANCES, Drift, compare_snapshots, snapshot
from slipbench.io import write_text

DEFAULT_STORE = Path("tests/regression")
DEFAULT_RUNS = 5


def _read_store(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        msg = f"{path}: not a readable regression file ({exc})"
        raise ArtifactError(msg) from exc
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        msg = f"{path}: schema {data.get('schema') if isinstance(data, dict) else None!r}, "
        msg += f"expected {SCHEMA!r}"
        raise ArtifactError(msg)
    return data


def _table(drifts: list[Drift]) -> list[str]:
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
    ] = DEFAULT_STORE,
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
    ] = DEFAULT_RUNS,
) -> None:
    """Re-run synth and a fixed-seed compare per case; compare with the stored results.

    Compares mu, P, the gains and every metric mean per controller against
    <store>/<name>.json with the tolerances mu 1e-6, P 1e-5, gains 1e-4 (relative, scaled)
    and metrics 1e-6 (relative). Exit 1 on drift, with a table of what moved.
    """
    cases: list[tuple[Path, dict | None]] = []
    if configs:
        for cfg_path in configs:
            name = load_config(cfg_path).name
            stored_path = store / f"{name}.json"
            if not stored_path.exists() and not update:
                msg = f"no stored case {stored_path} (run `slipbench regress --update {cfg_path}`)"
                raise UsageError(msg)
            cases.append((cfg_path, _read_store(stored_path) if stored_path.exists() else None))
    else:
        files = sorted(store.glob("*.json"))
        if not files:
            msg = f"no stored cases in {store}"
            raise UsageError(msg)
        for f in files:
            data = _read_store(f)
            cases.append((Path(data["config"]), data))

    all_drifts: list[Drift] = []
    for cfg_path, stored in cases:
        cfg = load_config(cfg_path)
        n_runs = int(stored["runs"]) if stored else runs
        seed = int(stored["seed"]) if stored else cfg.simulation.seed
        now = snapshot(cfg, n_runs, seed, cfg_path.as_posix())
        drifts = compare_snapshots(stored, now) if stored else []
        if update:
            write_text(store / f"{cfg.name}.json", json.dumps(now, indent=1) + "\n")
            what = (
                "new case"
                if stored is None
                else f"{len(drifts)} quantities changed"
                if drifts
                else "no change"
            )
            echo(f"{cfg.name}: stored {store / (cfg.name + '.json')} ({what})")
            if drifts:
                echo("\n".join(_table(drifts)))
        else:
            status = "ok" if not drifts else f"DRIFT in {len(drifts)} quantities"
            echo(
                f"{cfg.name}: mu {now['mu']:.6g}, {len(now['metrics'])} controllers x "
                f"{len(next(iter(now['metrics'].values())))} metrics, {n_runs} runs, seed "
                f"{seed}: {status}"
            )
        all_drifts += drifts
    if all_drifts and not update:
        echo()
        echo("\n".join(_table(all_drifts)))
        echo(
            f"tolerances: {', '.join(f'{k} {v:g}' for k, v in TOLERANCES.items())} "
            "(see slipbench/regression.py); `slipbench regress --update` accepts the new values"
        )
        raise typer.Exit(1)
