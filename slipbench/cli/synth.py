"""``slipbench synth``: solve problem (40), certify it, write the HDF5 gain artefact."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from slipbench.cli.common import DEFAULT_CONFIG, ConfigArg, SetOpt, certificate_lines, echo
from slipbench.config.schema import load_config
from slipbench.experiments.gains import ensure_gains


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
    cfg = load_config(config, set_ or ())
    outcome = ensure_gains(cfg, out, force=force)
    art = outcome.artifact
    if outcome.action == "up-to-date":
        echo(f"{art.path}: up to date (config_sha256 {art.config_sha256[:12]}...), no solve")
    else:
        echo(f"solved problem (40) for '{cfg.name}' ({outcome.reason})")
    a = art.attrs
    echo(f"  model {art.model}, solver {art.solver}, status {art.status}")
    echo(f"  mu = {art.mu:.6g}   (cost-to-go bound on Psi; valid because the certificate passed)")
    echo(
        f"  timings: compile {float(a['compile_s']):.3f} s, solver {float(a['solve_s']):.3f} s, "
        f"certificate {float(a['certificate_s']):.3f} s, total {float(a['total_s']):.3f} s"
        + ("  (from the stored solve)" if outcome.action == "up-to-date" else "")
    )
    rc = art.recheck
    echo(
        f"  certificate: {'PASSED' if rc is not None and rc.passed else 'FAILED'} "
        f"(recomputed with numpy from the stored P, mu, K_j)"
    )
    for line in certificate_lines(rc.to_attrs()):
        echo(line)
    echo(f"  wrote {art.path}" if outcome.action == "solved" else f"  artefact {art.path}")
