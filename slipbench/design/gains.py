"""Certified gains: the one object a fresh solve and a loaded artefact both give.

:class:`CertifiedGains` holds what a design is (P, S, mu, the vertex gains and Gamma), the
certificate that was computed for it *by slipbench's own numpy check*, and where it came from
(config hash, solver, timings).  It is only ever constructed for a design whose certificate
passed: :meth:`CertifiedGains.from_synthesis` raises :class:`~slipbench.errors.DesignUncertified`
otherwise, and :func:`slipbench.design.artifact.read_artifact` re-checks on load.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.controllers.base import LawContext
from slipbench.design.certificate import Certificate
from slipbench.design.law import Law
from slipbench.design.spec import DesignSpec
from slipbench.errors import DesignUncertified

__all__ = ["CertifiedGains", "FixedDesign", "Timings", "data_sha256"]

_HASHED = ("mu", "S", "P", "gains", "vertices")


def data_sha256(arrays: dict) -> str:
    """SHA-256 over the little-endian float64 bytes of mu, S, P, gains, vertices, in that order."""
    h = hashlib.sha256()
    for key in _HASHED:
        h.update(np.ascontiguousarray(arrays[key], dtype="<f8").tobytes())
    return h.hexdigest()


@dataclass(frozen=True, eq=False)
class FixedDesign:
    """The unscheduled design ``lmi_fixed``: problem (40) with one gain for every vertex.

    Attributes
    ----------
    status : str
        ``certified`` (solved, and the same certificate passed with the constant gain),
        ``infeasible``, ``solver_failed`` or ``uncertified``.
    reason : str
        Why it is not certified (empty when it is).
    mu : float
        Its cost bound (NaN unless certified); never below the scheduled mu.
    P, S : (3, 3) arrays or None
        Its ellipsoid.
    gain : (2, 3) array or None
        The constant K, ``u = K e``.
    certificate : Certificate or None
        slipbench's check of ``(P, mu, K_j = K for all j)``.
    """

    status: str
    reason: str = ""
    mu: float = float("nan")
    P: NDArray | None = None
    S: NDArray | None = None
    gain: NDArray | None = None
    certificate: Certificate | None = field(default=None, repr=False)

    @property
    def certified(self) -> bool:
        return self.status == "certified"

    def gains(self, n_vertices: int) -> NDArray:
        """The constant gain repeated for every vertex, (n, 2, 3)."""
        return np.broadcast_to(np.asarray(self.gain, dtype=float), (n_vertices, 2, 3)).copy()

    def data_sha256(self) -> str:
        """SHA-256 of its stored numbers (mu, S, P, gain); '' when not certified."""
        if not self.certified:
            return ""
        h = hashlib.sha256()
        for x in (self.mu, self.S, self.P, self.gain):
            h.update(np.ascontiguousarray(x, dtype="<f8").tobytes())
        return h.hexdigest()


@dataclass(frozen=True)
class Timings:
    """Wall times of the solve that produced the gains [s].

    ``compile_s`` is 0 when a compiled problem was re-used (DPP); ``solve_s`` is the solver's own
    time; ``certificate_s`` the numpy certificate; ``total_s`` the whole synthesis.
    """

    compile_s: float
    solve_s: float
    certificate_s: float
    total_s: float


@dataclass(frozen=True, eq=False)
class CertifiedGains:
    """A design that passed the certificate; see :func:`slipbench.synthesize`.

    Attributes
    ----------
    spec : DesignSpec
        The design data the gains were certified for.
    mu : float
        Certified cost bound of (40): ``sum e'Qe + u'Ru <= mu`` from any e(0) in Psi.
    P, S : (3, 3) arrays
        ``S = P^-1``; the invariant ellipsoid is ``e'Pe <= 1``.
    gains : (16, 2, 3) array
        Vertex gains ``K_j`` (``u = K e``), in the order of ``vertices``.
    vertices : (16, 4) array
        Gamma vertices, columns v_r_ref [m/s], v_l_ref [m/s], i_r [-], i_l [-].
    certificate : Certificate
        slipbench's numpy check of (P, mu, K_j) (``.passed`` is always True here).
    config_sha256 : str
        Hash of the design part of the config (robot, sample_time, design).
    config_name, config_yaml : str
        The experiment's name and the validated config as YAML.
    solver, status : str
        Conic solver and its status (always ``optimal``).
    timings : Timings
        Of the solve that produced the gains (a loaded artefact keeps the stored ones).
    created_utc, slipbench_version : str
        Provenance of the solve.
    path : Path or None
        Where the artefact is on disk (None until saved).
    fixed : FixedDesign or None
        The unscheduled design of the same problem (None: not solved, e.g. a
        ``slipbench.gains/1`` artefact).
    """

    spec: DesignSpec
    mu: float
    P: NDArray
    S: NDArray
    gains: NDArray
    vertices: NDArray
    certificate: Certificate = field(repr=False)
    config_sha256: str
    config_name: str
    config_yaml: str = field(repr=False)
    solver: str
    status: str
    timings: Timings = field(repr=False)
    solver_options: dict = field(default_factory=dict, repr=False)
    attempts: tuple[str, ...] = field(default=(), repr=False)
    created_utc: str = ""
    slipbench_version: str = ""
    path: Path | None = None
    fixed: FixedDesign | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        for name in ("P", "S", "gains", "vertices"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if not self.certificate.passed:
            raise DesignUncertified(_uncertified(self.certificate))

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_synthesis(
        cls, result, *, config_sha256: str, config_name: str, config_yaml: str
    ) -> CertifiedGains:
        """Wrap a :class:`~slipbench.design.synthesis.SynthesisResult` whose certificate passed.

        Raises
        ------
        DesignUncertified
            When the solver's answer fails the certificate (raised by the constructor).
        """
        from slipbench import __version__

        return cls(
            spec=result.spec,
            mu=float(result.mu),
            P=result.P,
            S=result.S,
            gains=result.gains,
            vertices=result.vertices,
            certificate=result.certificate,
            config_sha256=config_sha256,
            config_name=config_name,
            config_yaml=config_yaml,
            solver=result.solver,
            status=result.status,
            timings=Timings(result.compile_s, result.solve_s, result.certificate_s, result.total_s),
            solver_options=dict(result.solver_options),
            attempts=tuple(result.attempts),
            created_utc=datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            slipbench_version=__version__,
        )

    # ------------------------------------------------------------------ views

    @property
    def model(self) -> str:
        """The LPV linearisation (``paper`` or ``jacobian``)."""
        return self.spec.model

    @property
    def data_sha256(self) -> str:
        """Hash of the stored numbers (see :func:`data_sha256`)."""
        arrays = {"mu": self.mu, "S": self.S, "P": self.P, "gains": self.gains}
        return data_sha256({**arrays, "vertices": self.vertices})

    def law(self) -> Law:
        """The deployed law ``(e, v_ref, slip_est) -> wheel speeds``, batched (see
        :class:`slipbench.design.law.Law`)."""
        return Law(self.gains, self.vertices, self.spec.wheel_base, self.spec.max_wheel_speed)

    def context(self) -> LawContext:
        """What a controller factory needs of this design."""
        s = self.spec
        fixed = self.fixed
        return LawContext(
            s.wheel_base,
            s.sample_time,
            s.max_wheel_speed,
            s.model,
            self.gains,
            self.vertices,
            fixed_gain=fixed.gain if fixed is not None and fixed.certified else None,
            fixed_status=_fixed_status(fixed),
        )

    def save(self, path: Path | str) -> Path:
        """Write the HDF5 artefact (``slipbench.gains/2``) atomically; returns the path."""
        from slipbench.design.artifact import write_artifact

        return write_artifact(Path(path), self)

    def at(self, path: Path) -> CertifiedGains:
        """The same gains, recorded as stored at ``path``."""
        return replace(self, path=Path(path))


def _fixed_status(fixed: FixedDesign | None) -> str:
    if fixed is None:
        return (
            "not stored in this artefact (written before slipbench.gains/2; re-run synth --force)"
        )
    if fixed.certified:
        return "certified"
    return f"{fixed.status}: {fixed.reason}"


def _uncertified(cert: Certificate) -> str:
    return f"design fails the certificate, not written: {cert.failures[0]}"
