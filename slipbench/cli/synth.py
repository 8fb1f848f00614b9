"""``slipbench synth``: solve problem (40), certify it, write the HDF5 gain artefact."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli.common import DEFAULT_CONFIG, ConfigArg, SetOpt, certificate_lines, echo
from slipbench.errors import (
    DesignError,
    DesignInfeasible,
    DesignRefused,
    DesignUncertified,
    SolverFailed,
)
from slipbench.io import json_text, stdout_to_stderr

_STATUS = {
    DesignRefused: "refused",
    DesignInfeasible: "infeasible",
    SolverFailed: "solver_failed",
    DesignUncertified: "uncertified",
}


def _status(exc: DesignError) -> str:
    return next(v for k, v in _STATUS.items() if isinstance(exc, k))


_NOTHING_FOUND = (
    "No change of one key, of a whole vector or of two keys certifies it within the search "
    "budget; for a robot of your own, `{init}` writes a config it can follow."
)


def init_hint(cfg) -> str:
    """The ``slipbench init`` command for a robot of one's own, with this config's numbers."""
    r = cfg.robot
    return (
        f"slipbench init --out my.yaml --wheel-base {r.wheel_base:g} "
        f"--max-wheel-speed {r.max_wheel_speed:g} --sample-time {cfg.sample_time:g}"
    )


def _searched(exc: DesignError, advise: bool) -> bool:
    """Whether the advice searches (not for refusals that name a key without a number)."""
    return advise and not (isinstance(exc, DesignRefused) and exc.eta_bar is None)


def _advice(cfg, exc: DesignError, advise: bool):
    """The checked config changes (see :func:`slipbench.studies.advice.advise`)."""
    return api.advise(cfg) if _searched(exc, advise) else ()


def synth(
    config: ConfigArg = DEFAULT_CONFIG,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Artefact path (default: artifacts/<name>.h5)."),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Re-solve even if the artefact is up to date.")
    ] = False,
    json_out: Annotated[
        bool,
        typer.Option(
            "--json",
            help="Print one JSON object: status (certified, refused, infeasible, solver_failed, "
            "uncertified), mu, certificate, reason, suggestions [{set, why}], attempts (form, "
            "solver, settings and outcome of each), and for a certified design its solver and "
            "rung (the attempt that certified); slip_error_tolerated (delta*), "
            "slip_error_refuted, analysis_slip_error, ultimate_level and mu_homogeneous: what "
            "the design guarantees for the LPV model (14) under a bounded slip-estimate error "
            "(null when not stored or not finite); for a certified design, warnings: the lines "
            "also printed on stderr (a design.slip range that excludes 0).",
        ),
    ] = False,
    advice: Annotated[
        bool,
        typer.Option(
            "--advice/--no-advice",
            help="When the design does not certify, search (~12 s) for config changes (one key, "
            "a whole vector, two keys) that make it certify, each checked by synth's own solve.",
        ),
    ] = True,
    set_: SetOpt = None,
) -> None:
    """Solve the LMI problem (40), certify the answer, and write gains + P to HDF5.

    Units: wheel speeds m/s, errors m and rad, T_m s. mu is the bound on the cost-to-go
    sum(e'Qe + u'Ru) over the performance region Psi. Exit 3 if the design is refused,
    infeasible or fails the certificate (nothing is written then); the config changes that
    would make it certify are printed after the reason.
    """
    cfg = api.load_config(config, set_)
    try:
        prep = api.prepare(cfg, closed_loop=False, source=str(config))
        with stdout_to_stderr(json_out):  # a verbose solver's log: stdout is the JSON's
            outcome = api.ensure_gains(prep, out, force=force)
    except DesignError as exc:
        with stdout_to_stderr(json_out):
            suggestions = _advice(cfg, exc, advice)
        if json_out:
            body = _failure_json(cfg, exc, suggestions)
            if _searched(exc, advice) and not suggestions:
                body["hint"] = _NOTHING_FOUND.format(init=init_hint(cfg))
            echo(json_text(body, indent=1))
            raise typer.Exit(exc.exit_code) from None
        echo(f"{cfg.name}: {_status(exc)}: {exc}")
        if suggestions:
            echo("Each of these config changes makes it certify (checked by a solve as synth's):")
            for s in suggestions:
                echo(f"  --set {s.set:<40}  {s.why}")
        elif _searched(exc, advice):
            echo(_NOTHING_FOUND.format(init=init_hint(cfg)))
        raise
    gains = outcome.gains
    # after success only: a failure is its one error line
    warnings = [w for w in (prep.range_warning(),) if w]
    for warning in warnings:
        typer.echo(f"slipbench: warning: {warning}", err=True)
    if json_out:
        echo(json_text({**_success_json(cfg, outcome), "warnings": warnings}, indent=1))
        return
    if outcome.action == "up-to-date":
        echo(f"{gains.path}: up to date (config_sha256 {gains.config_sha256[:12]}...), no solve")
    else:
        echo(f"solved problem (40) for '{cfg.name}' ({outcome.reason})")
    t = gains.timings
    echo(
        f"  model {gains.model}, formulation {gains.spec.formulation}, solver {gains.solver}, "
        f"status {gains.status}"
    )
    if len(gains.attempts) > 1:
        echo(f"  settings tried: {'; '.join(gains.attempts)}")
    echo(f"  mu = {gains.mu:.6g}   (cost-to-go bound on Psi; valid because the certificate passed)")
    if (rob := gains.robust) is not None:
        echo(
            f"  robust to slip-estimate errors |i - i^| <= {rob.slip_estimate_error:g}: "
            f"{rob.cover_splits}x{rob.cover_splits} synthesis cover, S-procedure rate "
            f"kappa = {rob.kappa:.6g} ({rob.rate_solves} solves of the rate search)"
        )
    echo(f"  {fixed_line(gains)}")
    echo(
        f"  timings: compile {t.compile_s:.3f} s, solver {t.solve_s:.3f} s, "
        f"certificate {t.certificate_s:.3f} s, total {t.total_s:.3f} s"
        + ("  (from the stored solve)" if outcome.action == "up-to-date" else "")
    )
    how = "of this solve" if outcome.action == "solved" else "recomputed on load"
    echo(f"  certificate: PASSED ({how}, with numpy from P, mu, K_j)")
    for line in certificate_lines(gains.certificate, gains.slip.checks() if gains.slip else ()):
        echo(line)
    echo(f"  {slip_line(gains.slip)}")
    if gains.fixed is not None and gains.fixed.certified:
        echo(f"  unscheduled design (lmi_fixed): {slip_line(gains.fixed.slip)}")
    if gains.slip is not None:
        echo(f"    ({api.SLIP_ERROR_SCOPE})")
    echo(f"  wrote {gains.path}" if outcome.action == "solved" else f"  artefact {gains.path}")


def fixed_line(gains) -> str:
    """One line on the unscheduled design (``lmi_fixed``) next to the scheduled mu."""
    fixed = gains.fixed
    if fixed is None:
        return "unscheduled design (lmi_fixed): not in this artefact (slipbench.gains/1)"
    if not fixed.certified:
        return f"unscheduled design (lmi_fixed): {fixed.status} ({fixed.reason})"
    ratio = fixed.mu / gains.mu
    return (
        f"unscheduled design (lmi_fixed, one gain for all vertices): mu = {fixed.mu:.6g}, "
        f"{ratio:.4g}x the scheduled mu (certified)"
    )


def slip_line(slip) -> str:
    """The line on the slip-estimate error figures (or why the artefact has none)."""
    if slip is not None:
        return slip.line()
    return (
        "slip-estimate error tolerated: not stored in this artefact (written before slipbench "
        "stored it); `synth --force` computes and stores it"
    )


#: The keys of ``synth --json`` for the slip-estimate error figures (null when not stored).
_SLIP_KEYS = (
    "slip_error_tolerated",
    "slip_error_refuted",
    "analysis_slip_error",
    "ultimate_level",
    "mu_homogeneous",
)


def _slip_json(slip) -> dict:
    if slip is None:
        return {"slip_analysis": None, **dict.fromkeys(_SLIP_KEYS)}
    body = slip.to_json()
    return {"slip_analysis": body, **{k: body[k] for k in _SLIP_KEYS}}


def _success_json(cfg, outcome) -> dict:
    g = outcome.gains
    cert = {k: v for k, v in g.certificate.to_attrs().items() if k != "failures"}
    fixed = g.fixed.slip if g.fixed is not None and g.fixed.certified else None
    return {
        "status": "certified",
        "config": cfg.name,
        "mu": g.mu,
        "mu_fixed": g.fixed.mu if g.fixed is not None and g.fixed.certified else None,
        "fixed_status": None if g.fixed is None else g.fixed.status,
        "certificate": cert,
        **_slip_json(g.slip),
        "fixed_slip_analysis": None if fixed is None else fixed.to_json(),
        "reason": "",
        "suggestions": [],
        "attempts": list(g.attempts),
        "robust_synthesis": None if g.robust is None else g.robust.to_attrs(),
        "solver": g.solver,
        "rung": len(g.attempts),
        "artifact": str(g.path),
        "action": outcome.action,
    }


def _failure_json(cfg, exc: DesignError, suggestions) -> dict:
    tried = list(getattr(exc, "tried", ()) or ())
    return {
        "status": _status(exc),
        "config": cfg.name,
        "mu": None,
        "certificate": None,
        **_slip_json(None),
        "reason": str(exc),
        "suggestions": [s.to_json() for s in suggestions],
        "attempts": tried,
    }
