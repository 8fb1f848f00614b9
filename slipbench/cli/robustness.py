"""``slipbench robustness``: the slip-estimation study (``make robustness``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli.common import echo, seed_option


def robustness(
    configs: Annotated[
        list[Path] | None,
        typer.Argument(
            help="Configs to study, each at its own sample_time (default: the paper config at "
            "0.1 s and 0.02 s, jackal, turtlebot3_burger)."
        ),
    ] = None,
    runs: Annotated[
        int, typer.Option("--runs", min=1, max=100_000, help="Monte Carlo runs per closed loop.")
    ] = 100,
    seed: Annotated[int, seed_option("Root seed of the runs.")] = 0,
    out_dir: Annotated[
        Path, typer.Option("--out", help="Directory for robustness.md/.json and mu_vs_delta.png.")
    ] = Path("out/robustness"),
) -> None:
    """What the certificate guarantees when the slip is only estimated, and what the closed
    loop shows.

    Per config: delta* of the nominal design (the largest |i - i_hat| [-] for which E(P) is
    certified invariant, LPV model (14)), mu of robust designs (design.slip_estimate_error)
    against delta up to the largest that certifies, the closed loop of `adaptive` with the
    nominal and a robust design under the config's Gaussian estimate noise and under the same
    noise bounded at the robust design's delta, and the share of samples whose estimate error
    exceeds delta*. Minutes: each robust synthesis takes seconds to tens of seconds.
    """
    results = api.robustness(
        configs, runs, seed, out=out_dir, log=lambda s: typer.echo(s, err=True)
    )
    for r in results:
        echo(
            f"{r.label}: nominal delta* = {r.nominal_tolerated:.4g} (refuted at "
            f"{r.nominal_refuted:.4g}); largest delta certified robustly {r.largest_certified:.4g}"
        )
    echo(f"wrote {out_dir / 'robustness.md'}, robustness.json, mu_vs_delta.png")
