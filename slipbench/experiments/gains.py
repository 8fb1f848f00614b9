"""Obtain certified gains for a prepared experiment: reuse a valid artefact, or solve and write.

This module sits at the edge with :mod:`slipbench.design.artifact`: it reads and writes files but
prints nothing; it returns what happened so the caller can say it.  The certificate runs once
per solve: after writing a fresh solve, the read-back compares the stored hashes with the ones
in memory instead of re-running the LMI check.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from slipbench.config import dump_yaml
from slipbench.design.artifact import stored_identity
from slipbench.design.gains import CertifiedGains, FixedDesign
from slipbench.errors import ArtifactError, DesignInfeasible, SolverFailed
from slipbench.experiments.prepare import Prepared
from slipbench.io import check_output_file

__all__ = [
    "GainsOutcome",
    "default_artifact_path",
    "ensure_gains",
    "load_gains",
    "reporting_slip_error",
    "solve",
    "solve_fixed",
    "solve_scheduled",
]


def default_artifact_path(name: str) -> Path:
    """``artifacts/<name>.h5``, relative to the working directory."""
    return Path("artifacts") / f"{name}.h5"


@dataclass(frozen=True, eq=False)
class GainsOutcome:
    """What :func:`ensure_gains` did.

    ``action`` is ``"up-to-date"`` (existing artefact reused) or ``"solved"`` (written now);
    ``reason`` says why a solve happened.
    """

    gains: CertifiedGains
    action: str
    reason: str


def reporting_slip_error(config) -> tuple[float, str]:
    """The bound ``delta_a`` on ``|i - i_hat|`` at which synth analyses every design, and the
    config key it comes from: ``design.slip_estimate_error`` when the config has it and it is
    > 0 (the bound the design was made robust to), else ``simulation.noise.slip_std`` (one
    sigma of the estimate noise the simulation feeds the controllers; a Gaussian error exceeds
    it in about a third of the samples, so this is the scale of the error, not its bound)."""
    robust_bound = float(getattr(config.design, "slip_estimate_error", 0.0) or 0.0)
    if robust_bound > 0:
        return robust_bound, "design.slip_estimate_error"
    return float(config.simulation.noise.slip_std), "simulation.noise.slip_std"


def solve(prep: Prepared, *, problem=None, slip_analysis: bool = True) -> CertifiedGains:
    """Solve problem (40) for ``prep`` and certify it (nothing is written).

    With ``slip_analysis`` (the default, what synth stores), both designs also get their
    slip-estimate error figures (:meth:`CertifiedGains.analysed` at
    :func:`reporting_slip_error`; a few seconds).

    Raises
    ------
    DesignInfeasible, SolverFailed, DesignUncertified
        See :func:`slipbench.design.synthesis.synthesize`.
    """
    cfg = prep.config
    gains = certified_gains(prep, solve_scheduled(prep, problem=problem))
    fixed = solve_fixed(prep.spec, cfg.design.solver, cfg.design.solver_options)
    gains = replace(gains, fixed=fixed)
    return gains.analysed(*reporting_slip_error(cfg)) if slip_analysis else gains


def certified_gains(prep: Prepared, result) -> CertifiedGains:
    """The :class:`CertifiedGains` of a scheduled ``result`` of ``prep``'s config (its hash,
    name and YAML recorded); raises ``DesignUncertified`` when the certificate failed."""
    cfg = prep.config
    return CertifiedGains.from_synthesis(
        result, config_sha256=prep.config_sha256, config_name=cfg.name, config_yaml=dump_yaml(cfg)
    )


def solve_scheduled(prep: Prepared, *, problem=None, diagnose: bool = True):
    """The scheduled design of ``prep`` as ``synth`` solves it: the config's solver and settings
    ladder, a freshly built problem unless ``problem`` is given (the advice checks each
    suggestion with this call).  Returns the ``SynthesisResult`` (certified or not)."""
    from slipbench.design.synthesis import synthesize  # cvxpy only when a solve is needed

    design = prep.config.design
    return synthesize(
        prep.spec,
        design.solver,
        problem=problem,
        solver_options=design.solver_options,
        diagnose=diagnose,
    )


def solve_fixed(spec, solver: str, solver_options: dict, *, problem=None) -> FixedDesign:
    """The unscheduled design (problem (40) with Y_j = Y), certified by the same certificate;
    never raises for a design problem (that is its status)."""
    from slipbench.design.synthesis import synthesize

    try:
        r = synthesize(
            spec,
            solver,
            problem=problem,
            solver_options=solver_options,
            diagnose=False,
            fixed=True,
        )
    except DesignInfeasible as exc:
        return FixedDesign("infeasible", str(exc))
    except SolverFailed as exc:
        return FixedDesign("solver_failed", str(exc))
    if not r.certificate.passed:
        return FixedDesign("uncertified", r.certificate.failures[0])
    return FixedDesign("certified", "", float(r.mu), r.P, r.S, r.gains[0].copy(), r.certificate)


def ensure_gains(prep: Prepared, out: Path | None = None, *, force: bool = False) -> GainsOutcome:
    """Reuse ``out`` if it holds a valid artefact for ``prep``; otherwise solve and write it.

    Raises
    ------
    DesignInfeasible, SolverFailed
        From the solve.
    DesignUncertified
        When the solver's answer fails the certificate (nothing is written).
    OutputError
        When ``out`` cannot be written.
    """
    out = Path(out) if out is not None else default_artifact_path(prep.name)
    reason = "--force given" if force else "no artefact yet"
    if not force and out.exists():
        try:
            gains = CertifiedGains.read(out, expected_sha256=prep.config_sha256, spec=prep.spec)
        except ArtifactError as exc:
            reason = f"existing artefact not reusable: {exc}"
        else:
            if gains.fixed is not None:
                return GainsOutcome(gains, "up-to-date", "same config_sha256")
            reason = "existing artefact (slipbench.gains/1) has no unscheduled design"
    check_output_file(out)  # before the solve, not after it
    gains = solve(prep)
    gains.save(out)
    if stored_identity(out)[1:] != (gains.config_sha256, gains.data_sha256):
        msg = f"{out}: the artefact read back does not hold what was written"
        raise ArtifactError(msg)
    return GainsOutcome(gains.at(out), "solved", reason)


def load_gains(path: Path, prep: Prepared) -> CertifiedGains:
    """Read a user-given artefact; it must belong to ``prep`` (else the message names both
    configs and the command that makes the right artefact) and pass the re-check."""
    path = Path(path)
    name, sha, _ = stored_identity(path)
    if sha != prep.config_sha256:
        config = prep.source or f"<the config of {prep.name!r}>"
        msg = (
            f"{path}: this artefact belongs to config {name or '?'!r} (config_sha256 "
            f"{sha[:12]}...), not to {prep.name!r} ({prep.config_sha256[:12]}...); make the "
            f"right one with `slipbench synth {config} --out {path} --force`, or drop --gains"
        )
        raise ArtifactError(msg)
    return CertifiedGains.read(path, expected_sha256=prep.config_sha256, spec=prep.spec)
