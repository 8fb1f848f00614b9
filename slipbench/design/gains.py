"""Certified gains: the one object a fresh solve and a loaded artefact both give.

:class:`CertifiedGains` holds what a design is (P, S, mu, the vertex gains and Gamma), the
certificate that was computed for it *by slipbench's own numpy check*, and where it came from
(config hash, solver, timings).  It is only ever constructed for a design whose certificate
passed: :meth:`CertifiedGains.from_synthesis` raises :class:`~slipbench.errors.DesignUncertified`
otherwise, and :meth:`CertifiedGains.read` re-checks an artefact on load (the file itself is
read and written by the codec ``slipbench.design.artifact``).  Where a command's gains come
from (a path, the reused artefact, a fresh solve) is :mod:`slipbench.experiments.obtain`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from slipbench.design import artifact, robust
from slipbench.design.certificate import Certificate, certify
from slipbench.design.law import Law
from slipbench.design.robust import RobustSynthesis
from slipbench.design.spec import DesignSpec
from slipbench.design.tolerance import SlipTolerance, slip_tolerance
from slipbench.errors import ArtifactError, DesignError, DesignUncertified, UsageError
from slipbench.io import utc_timestamp

__all__ = ["CertifiedGains", "FixedDesign", "Timings"]

_TIMINGS = ("compile_s", "solve_s", "certificate_s", "total_s")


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
    slip : SlipTolerance or None
        Its slip-estimate error figures, as stored at synth time (None: not certified, or an
        artefact written before they were stored; :meth:`analyse` computes them).
    """

    status: str
    reason: str = ""
    mu: float = float("nan")
    P: NDArray | None = None
    S: NDArray | None = None
    gain: NDArray | None = None
    certificate: Certificate | None = field(default=None, repr=False)
    slip: SlipTolerance | None = field(default=None, repr=False)

    @property
    def certified(self) -> bool:
        return self.status == "certified"

    def gains(self, n_vertices: int) -> NDArray:
        """The constant gain repeated for every vertex, (n, 2, 3)."""
        return np.broadcast_to(np.asarray(self.gain, dtype=float), (n_vertices, 2, 3)).copy()

    def data_sha256(self) -> str:
        """SHA-256 of its stored numbers (mu, S, P, gain); '' when not certified."""
        return self.record().data_sha256()

    def analyse(self, spec: DesignSpec, slip_error: float) -> robust.SlipAnalysis:
        """``slipbench.design.robust.analyse`` of ``(P, K)`` at ``|i - i_hat| <=
        slip_error`` for ``spec`` (the scheduled design's); see
        :meth:`CertifiedGains.analyse`."""
        if not self.certified:
            msg = f"the unscheduled design is {self.status}, there is nothing to analyse"
            raise UsageError(msg)
        return _analyse(spec, self.P, self.gains(len(spec.vertices)), slip_error, self.slip)

    def analysed(self, spec: DesignSpec, slip_error: float, basis: str) -> FixedDesign:
        """The same design with its ``slip`` figures (unchanged when not certified)."""
        if not self.certified:
            return self
        gains = self.gains(len(spec.vertices))
        return replace(self, slip=slip_tolerance(spec, self.P, gains, slip_error, basis))

    def record(self) -> artifact.FixedRecord:
        """Its group ``fixed`` of the artefact."""
        if not self.certified:
            return artifact.FixedRecord(self.status, self.reason)
        cert = self.certificate.to_attrs() if self.certificate is not None else {}
        if self.slip is not None:
            cert = {**cert, **self.slip.to_attrs()}
        return artifact.FixedRecord(
            self.status, self.reason, self.mu, S=self.S, P=self.P, gain=self.gain, certificate=cert
        )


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
    slip : SlipTolerance or None
        The slip-estimate error figures computed at synth time and stored in the artefact's
        ``certificate`` group (None: not computed, or an artefact written before they were
        stored; :attr:`slip_error_tolerated` and :meth:`analyse` compute them on demand).
    robust : RobustSynthesis or None
        How a design robust to ``design.slip_estimate_error > 0`` was solved (synthesis cover,
        S-procedure rate); None for exact slip.  Stored as the root attributes ``robust_*``.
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
    slip: SlipTolerance | None = field(default=None, repr=False)
    robust: RobustSynthesis | None = field(default=None, repr=False)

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
        """Wrap a ``slipbench.design.synthesis.SynthesisResult`` whose certificate passed.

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
            created_utc=utc_timestamp(),
            slipbench_version=__version__,
            robust=getattr(result, "robust", None),
        )

    @classmethod
    def read(
        cls,
        path: Path | str,
        *,
        expected_sha256: str | None = None,
        spec: DesignSpec | None = None,
    ) -> CertifiedGains:
        """Read and check a gain artefact.

        Parameters
        ----------
        path : Path
            The ``.h5`` file.
        expected_sha256 : str, optional
            The config hash the artefact must carry; a different one means it is stale.
        spec : DesignSpec, optional
            The design to check against; by default the config stored in the artefact (whose
            hash must match).  The certificate is recomputed from the stored P, mu and gains
            (milliseconds) and must pass: an edited file is rejected.

        Raises
        ------
        ArtifactError
            Missing, truncated or not HDF5, another schema, missing or misshapen data, stale
            hash, or a failed re-check.
        """
        path = Path(path)
        rec = artifact.read_record(path)
        attrs, data = rec.attrs, rec.arrays
        if expected_sha256 is not None and attrs["config_sha256"] != expected_sha256:
            msg = (
                f"{path}: stale artefact: its config_sha256 {attrs['config_sha256'][:12]}... "
                f"differs from the config's {expected_sha256[:12]}... (re-run `slipbench synth "
                f"--force`)"
            )
            raise ArtifactError(msg)
        name = str(attrs.get("config_name", ""))
        if spec is None:
            spec, name = _stored_spec(path, attrs)
        if not np.allclose(data["vertices"], spec.vertices, rtol=0, atol=1e-12):
            msg = f"{path}: stored vertices do not match the config's Gamma"
            raise ArtifactError(msg)
        try:
            recheck = certify(spec, data["P"], float(data["mu"]), data["gains"])
        except (ValueError, np.linalg.LinAlgError) as exc:
            msg = f"{path}: certificate cannot be recomputed: {exc}"
            raise ArtifactError(msg) from exc
        if not recheck.passed:
            msg = f"{path}: stored gains fail the certificate on load ({recheck.failures[0]})"
            raise ArtifactError(msg)
        return cls(
            spec=spec,
            mu=float(data["mu"]),
            P=data["P"],
            S=data["S"],
            gains=data["gains"],
            vertices=data["vertices"],
            certificate=recheck,
            config_sha256=attrs["config_sha256"],
            config_name=name,
            config_yaml=attrs["config_yaml"],
            solver=attrs["solver"],
            status=attrs["status"],
            timings=Timings(*(float(attrs.get(k, float("nan"))) for k in _TIMINGS)),
            solver_options=json.loads(attrs.get("solver_options", "{}")),
            attempts=tuple(a for a in str(attrs.get("attempts", "")).split("\n") if a),
            created_utc=str(attrs.get("created_utc", "")),
            slipbench_version=str(attrs.get("slipbench_version", "")),
            path=path,
            fixed=_checked_fixed(path, spec, rec.fixed) if rec.fixed is not None else None,
            slip=_stored_slip(path, rec.certificate, "certificate"),
            robust=RobustSynthesis.from_attrs(attrs),
        )

    # ------------------------------------------------------------------ views

    @property
    def model(self) -> str:
        """The LPV linearisation (``paper`` or ``jacobian``)."""
        return self.spec.model

    @property
    def data_sha256(self) -> str:
        """Hash of the stored numbers (see ``slipbench.design.artifact.data_sha256``)."""
        return artifact.data_sha256(self._arrays())

    def _arrays(self) -> dict:
        return {
            "mu": self.mu,
            "S": self.S,
            "P": self.P,
            "gains": self.gains,
            "vertices": self.vertices,
        }

    @cached_property
    def slip_error_bounds(self) -> tuple[float, float]:
        """``(delta*, delta_refuted)`` of ``slipbench.design.robust.slip_error_bounds``:
        the stored figures, else computed once (about 3 s) and kept on this object."""
        if self.slip is not None:
            return self.slip.tolerated, self.slip.refuted
        return robust.slip_error_bounds(self.spec, self.P, self.gains)

    @property
    def slip_error_tolerated(self) -> float:
        """``delta*`` [-]: the largest bound on ``|i - i_hat|`` (per wheel) for which ``E(P)``
        is certified invariant for the LPV model (14) (see ``slipbench.design.robust``)."""
        return self.slip_error_bounds[0]

    def analyse(self, slip_error: float) -> robust.SlipAnalysis:
        """What the design guarantees for the LPV model (14) when ``|i - i_hat| <= slip_error``
        per wheel: ``slipbench.design.robust.analyse`` with these gains' spec (the stored
        analysis when ``slip_error`` is its bound).

        Raises
        ------
        UsageError
            For a bound that is not a finite number >= 0.
        """
        return _analyse(self.spec, self.P, self.gains, slip_error, self.slip)

    def analysed(self, slip_error: float, basis: str) -> CertifiedGains:
        """The same gains with the ``slip`` figures of both designs at the reporting bound
        ``slip_error`` (taken from the config key ``basis``), as synth stores them."""
        slip = slip_tolerance(self.spec, self.P, self.gains, slip_error, basis)
        fixed = self.fixed.analysed(self.spec, slip_error, basis) if self.fixed else None
        return replace(self, slip=slip, fixed=fixed)

    def law(self) -> Law:
        """The deployed law ``(e, v_ref, slip_est) -> wheel speeds``, batched (see
        :class:`slipbench.design.law.Law`)."""
        return Law(self.gains, self.vertices, self.spec.wheel_base, self.spec.max_wheel_speed)

    def save(self, path: Path | str) -> Path:
        """Write the HDF5 artefact (``slipbench.gains/2``) atomically; returns the path."""
        return artifact.write_record(Path(path), self.record())

    def record(self) -> artifact.ArtifactRecord:
        """What the artefact of these gains holds (see ``slipbench.design.artifact``)."""
        import cvxpy  # only for its version string

        attrs = {
            "config_sha256": self.config_sha256,
            "config_yaml": self.config_yaml,
            "config_name": self.config_name,
            "solver": self.solver,
            "status": self.status,
            "model": self.model,
            "slipbench_version": self.slipbench_version,
            "cvxpy_version": cvxpy.__version__,
            "created_utc": self.created_utc,
            **{key: float(getattr(self.timings, key)) for key in _TIMINGS},
            "solver_options": json.dumps(self.solver_options, sort_keys=True),
            "attempts": "\n".join(self.attempts),
            **(self.robust.to_attrs() if self.robust is not None else {}),
        }
        fixed = self.fixed.record() if self.fixed is not None else None
        cert = self.certificate.to_attrs()
        if self.slip is not None:
            cert.update(self.slip.to_attrs())
        return artifact.ArtifactRecord(attrs, self._arrays(), cert, fixed)

    def at(self, path: Path) -> CertifiedGains:
        """The same gains, recorded as stored at ``path``."""
        return replace(self, path=Path(path))


def _stored_spec(path: Path, attrs: dict) -> tuple[DesignSpec, str]:
    """The spec and name of the config stored in the artefact (its hash must match)."""
    from slipbench.config import config_sha256, parse_config
    from slipbench.config.load import yaml_mapping

    try:
        config = parse_config(yaml_mapping(attrs["config_yaml"], f"{path}: config_yaml"))
        spec = DesignSpec.from_config(config)
    except (DesignError, ValueError) as exc:
        msg = f"{path}: its stored config is not usable: {exc}"
        raise ArtifactError(msg) from exc
    if config_sha256(config) != attrs["config_sha256"]:
        msg = f"{path}: its stored config does not match its config_sha256"
        raise ArtifactError(msg)
    return spec, config.name


def _checked_fixed(path: Path, spec: DesignSpec, rec: artifact.FixedRecord) -> FixedDesign:
    """The stored unscheduled design, its certificate checked again (the codec checked its
    datasets and hash)."""
    if not rec.certified:
        return FixedDesign(rec.status or "unknown", rec.reason)
    fixed = FixedDesign("certified", "", rec.mu, rec.P, rec.S, rec.gain)
    recheck = certify(spec, fixed.P, fixed.mu, fixed.gains(len(spec.vertices)))
    if not recheck.passed:
        msg = f"{path}: the stored unscheduled gain fails the certificate ({recheck.failures[0]})"
        raise ArtifactError(msg)
    slip = _stored_slip(path, rec.certificate, "fixed/certificate")
    return replace(fixed, certificate=recheck, slip=slip)


def _stored_slip(path: Path, attrs: dict, group: str) -> SlipTolerance | None:
    """The slip-estimate error figures of a stored certificate group (None: not stored; they
    are covered by the artefact's ``meta_sha256``, which the codec checked)."""
    try:
        return SlipTolerance.from_attrs(attrs)
    except (ValueError, TypeError, KeyError) as exc:
        msg = f"{path}: group {group!r}: {exc}"
        raise ArtifactError(msg) from None


def _analyse(spec, P, gains, slip_error, stored: SlipTolerance | None) -> robust.SlipAnalysis:
    """:func:`robust.analyse` at ``slip_error`` (the stored analysis when it is at that bound)."""
    try:
        delta = float(slip_error)
    except (TypeError, ValueError):
        delta = float("nan")
    if not (np.isfinite(delta) and delta >= 0):
        msg = f"slip_error: expected a finite number >= 0, found {slip_error!r}"
        raise UsageError(msg)
    if stored is not None and stored.analysis.delta == delta:
        return stored.analysis
    return robust.analyse(spec, P, gains, delta)


def _uncertified(cert: Certificate) -> str:
    return f"design fails the certificate, not written: {cert.failures[0]}"
