"""``slipbench synth``: solve problem (40), certify it, write the HDF5 gain artefact."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from slipbench.cli.common import DEFAULT_CONFIG, ConfigArg, SetOpt, certificate_lines, echo
from slipbench.config import load_config
from slipbench.experiments.gains import ensure_gains
from slipbench.experiments.prepare import prepare


def synth(
    config: ConfigArg = DEFAULT_CONFIG,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Artefact path (default: artifacts/<name>.h5)."),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Re-solve even if the artefact is up to date.")
    ] = False,
    set_: SetOpt = None,
) -> None:
    """Solve the LMI problem (40), certify the answer, and write gains + P to HDF5.

    Units: wheel speeds m/s, errors m and rad, T_m s. mu is the bound on the cost-to-go
    sum(e'Qe + u'Ru) over the performance region Psi. Exit 3 if the design is refused,
    infeasible or fails the certificate (nothing is written then).
    """
    cfg = load_config(config, set_)
    outcome = ensure_gains(prepare(cfg, closed_loop=False), out, force=force)
    gains = outcome.gains
    if outcome.action == "up-to-date":
        echo(f"{gains.path}: up to date (config_sha256 {gains.config_sha256[:12]}...), no solve")
    else:
        echo(f"solved problem (40) for '{cfg.name}' ({outcome.reason})")
    t = gains.timings
    echo(f"  model {gains.model}, solver {gains.solver}, status {gains.status}")
    echo(f"  mu = {gains.mu:.6g}   (cost-to-go bound on Psi; valid because the certificate passed)")
    echo(
        f"  timings: compile {t.compile_s:.3f} s, solver {t.solve_s:.3f} s, "
        f"certificate {t.certificate_s:.3f} s, total {t.total_s:.3f} s"
        + ("  (from the stored solve)" if outcome.action == "up-to-date" else "")
    )
    how = "of this solve" if outcome.action == "solved" else "recomputed on load"
    echo(f"  certificate: PASSED ({how}, with numpy from P, mu, K_j)")
    for line in certificate_lines(gains.certificate.to_attrs()):
        echo(line)
    echo(f"  wrote {gains.path}" if outcome.action == "solved" else f"  artefact {gains.path}")
