"""How a command obtains its gains, the pipeline's step after :mod:`~slipbench.experiments.prepare`.

The gains themselves are :class:`slipbench.design.gains.CertifiedGains` (a certified design as
a value, with its checking reader ``CertifiedGains.read``); this module is the policy of where
a command's come from, one function per way, each built on the one before:

* :func:`load_gains` -- read an artefact *for a config*: its hash must be the config's (else a
  message naming both configs and the ``synth`` that makes the right one), then
  ``CertifiedGains.read`` re-checks it;
* :func:`ensure_gains` -- what ``slipbench synth`` does: reuse ``artifacts/<name>.h5`` when it
  is valid for the config, else solve (:func:`solve`), write and read back;
* :func:`obtain_gains` -- what every other command does with its ``--gains``: given gains (the
  hash checked), a path (:func:`load_gains`), or nothing (:func:`ensure_gains`).

and the solves behind them (:func:`solve`, :func:`solve_scheduled`, :func:`solve_fixed`,
:func:`synthesize`).  It reads and writes files but prints nothing; it returns what happened
so the caller can say it.  The certificate runs once per solve: after writing a fresh solve,
the read-back compares the stored hashes with the ones in memory instead of re-running the
LMI check.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from slipbench.config import dump_yaml
from slipbench.design.artifact import stored_identity
from slipbench.design.gains import CertifiedGains, FixedDesign
from slipbench.errors import ArtifactError, DesignInfeasible, SolverFailed
from slipbench.experiments.prepare import Prepared, prepare
from slipbench.io import check_output_file

__all__ = [
    "GainsOutcome",
    "default_artifact_path",
    "ensure_gains",
    "load_gains",
    "obtain_gains",
    "reporting_slip_error",
    "solve",
    "solve_fixed",
    "solve_scheduled",
    "synthesize",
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


def synthesize(config) -> CertifiedGains:
    """Solve the LMI problem (40) for ``config`` (a Config, a YAML path, or a
    :func:`slipbench.prepare`) and certify the answer (nothing is written).

    Returns :class:`~slipbench.CertifiedGains`: ``.mu``, ``.P``, ``.S``, ``.gains`` (16, 2, 3),
    ``.vertices`` (16, 4), ``.certificate``, ``.config_sha256``, ``.save(path)``, ``.law()``,
    and what it guarantees under slip-estimation error (:data:`~slipbench.api.SLIP_ERROR_SCOPE`):
    ``.slip_error_tolerated`` and ``.analyse(slip_error=delta)`` (a
    :class:`~slipbench.SlipAnalysis`).  Raises ``DesignRefused`` (meaningless design, nothing
    solved), ``DesignInfeasible`` (``.groups`` names the constraint groups), ``SolverFailed`` or
    ``DesignUncertified``.

    Examples
    --------
    >>> import slipbench
    >>> gains = slipbench.synthesize(slipbench.load_config("configs/paper.yaml"))
    >>> round(gains.mu, 3), gains.gains.shape, gains.certificate.passed
    (147.674, (16, 2, 3), True)
    >>> law = gains.law()
    >>> law([[0.0, 0.0, 0.0]], [[1.0, 1.0]], [[0.2, 0.2]])  # no error: v_ref / (1 - i)
    array([[1.25, 1.25]])
    >>> round(gains.slip_error_tolerated, 4)  # E(P) invariant for |i - i_hat| <= this
    0.012
    >>> a = gains.analyse(slip_error=0.01)
    >>> a.invariant, round(a.ultimate_level, 3)
    (True, 0.946)
    """
    return solve(prepare(config, closed_loop=False))


def ensure_gains(config, out: Path | str | None = None, *, force: bool = False) -> GainsOutcome:
    """Reuse the artefact ``out`` (default ``artifacts/<name>.h5``) if it is valid for
    ``config`` (a Config, a YAML path, or a prepared experiment), else synthesise, certify and
    write it (what ``slipbench synth`` does).  Returns a :class:`GainsOutcome`: ``.gains``,
    ``.action`` (``"up-to-date"`` or ``"solved"``) and ``.reason`` (why a solve happened).

    Raises
    ------
    DesignRefused, DesignInfeasible, SolverFailed
        From the solve (nothing is written).
    DesignUncertified
        When the solver's answer fails the certificate (nothing is written).
    OutputError
        When ``out`` cannot be written.

    Examples
    --------
    >>> import slipbench
    >>> slipbench.ensure_gains("configs/paper.yaml").gains.path.as_posix()  # reused or written
    'artifacts/paper.h5'
    >>> slipbench.ensure_gains("configs/paper.yaml").action  # now it is there
    'up-to-date'
    """
    prep = prepare(config, closed_loop=False)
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


def load_gains(path: Path | str, config=None) -> CertifiedGains:
    """Read a gain artefact (``.h5``) and re-check it: ``config`` (a Config, a YAML path, or a
    prepared experiment), if given, is the config it must belong to (same ``config_sha256``;
    else the message names both configs and the command that makes the right artefact); by
    default the config stored in the artefact, whose hash must match.  ``ArtifactError`` when it
    is missing, unreadable, edited, stale, or fails the certificate on load.

    Examples
    --------
    >>> import slipbench
    >>> cfg = slipbench.load_config("configs/paper.yaml")
    >>> path = slipbench.synthesize(cfg).save("artifacts/doc-paper.h5")
    >>> slipbench.load_gains(path, cfg).certificate.passed
    True
    >>> slipbench.load_gains(path, slipbench.load_config("configs/low_slip.yaml"))
    Traceback (most recent call last):
    ...
    slipbench.errors.ArtifactError: artifacts/doc-paper.h5: ...
    """
    path = Path(path)
    if config is None:
        return CertifiedGains.read(path)
    prep = prepare(config, closed_loop=False)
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


def obtain_gains(prep: Prepared, gains: CertifiedGains | Path | str | None = None):
    """The gains for ``prep`` and a note on how they were obtained (empty unless they were
    synthesised now): certified gains (their config hash must match), an artefact path (read and
    re-checked by :func:`load_gains`), or None: reuse ``artifacts/<name>.h5`` if valid, else
    synthesise and write it (:func:`ensure_gains`).  The first step of a command that may solve
    or write: every request is checked before it.

    Returns
    -------
    (CertifiedGains, str)
    """
    if isinstance(gains, CertifiedGains):
        if gains.config_sha256 != prep.config_sha256:
            msg = (
                f"the gains belong to another design (config_sha256 {gains.config_sha256[:12]}..., "
                f"this config's is {prep.config_sha256[:12]}...)"
            )
            raise ArtifactError(msg)
        return gains, ""
    if gains is not None:
        return load_gains(Path(gains), prep), ""
    outcome = ensure_gains(prep)
    note = ""
    if outcome.action == "solved":
        note = (
            f"synthesised {outcome.gains.path} first ({outcome.reason}); "
            f"mu = {outcome.gains.mu:.6g}, certificate passed"
        )
    return outcome.gains, note
