"""Glue between the CLI and the math: obtain a certified gain artefact for a config.

This module sits at the edge with :mod:`slipbench.design.artifact`: it reads and writes files but
prints nothing; it returns what happened so the CLI can say it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from slipbench.config.schema import Config, config_sha256, dump_yaml
from slipbench.design.artifact import GainArtifact, read_artifact, write_artifact
from slipbench.design.spec import DesignSpec
from slipbench.errors import ArtifactError, DesignUncertified

if TYPE_CHECKING:
    from slipbench.design.synthesis import SynthesisResult

__all__ = ["GainsOutcome", "default_artifact_path", "ensure_gains", "load_gains"]


def default_artifact_path(config: Config) -> Path:
    """``artifacts/<name>.h5``, relative to the working directory."""
    return Path("artifacts") / f"{config.name}.h5"


@dataclass(frozen=True, eq=False)
class GainsOutcome:
    """What :func:`ensure_gains` did.

    ``action`` is ``"up-to-date"`` (existing artefact reused), ``"solved"`` (written now);
    ``reason`` says why a solve happened; ``result`` is the fresh synthesis (None when reused).
    """

    artifact: GainArtifact
    action: str
    reason: str
    result: SynthesisResult | None


def ensure_gains(config: Config, out: Path | None = None, *, force: bool = False) -> GainsOutcome:
    """Reuse ``out`` if it holds a valid artefact for ``config``; otherwise solve and write it.

    Raises
    ------
    DesignRefused, DesignInfeasible, SolverFailed
        From the design check and the solve.
    DesignUncertified
        When the solver's answer fails the certificate (nothing is written).
    OutputError
        When ``out`` cannot be written.
    """
    spec = DesignSpec.from_config(config)
    out = Path(out) if out is not None else default_artifact_path(config)
    sha = config_sha256(config)
    reason = "--force given" if force else "no artefact yet"
    if not force and out.exists():
        try:
            art = read_artifact(out, expected_sha256=sha, spec=spec)
        except ArtifactError as exc:
            reason = f"existing artefact not reusable: {exc}"
        else:
            return GainsOutcome(art, "up-to-date", "same config_sha256", None)
    from slipbench.design.synthesis import (
        synthesize,  # cvxpy is only imported when a solve is needed
    )

    result = synthesize(spec, config.design.solver)
    if not result.certificate.passed:
        msg = f"design fails the certificate, not written: {result.certificate.failures[0]}"
        raise DesignUncertified(msg)
    write_artifact(out, result, sha, dump_yaml(config))
    art = read_artifact(out, expected_sha256=sha, spec=spec)
    return GainsOutcome(art, "solved", reason, result)


def load_gains(config: Config, path: Path) -> GainArtifact:
    """Read a user-given artefact; it must match ``config`` (hash) and pass the re-check."""
    return read_artifact(
        path, expected_sha256=config_sha256(config), spec=DesignSpec.from_config(config)
    )
