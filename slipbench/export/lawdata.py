"""The numbers of a certified law and where they came from, as the exporters need them, and
their JSON form (``slipbench.law/1``): :func:`write_json` writes it, :func:`load_law` reads it."""

from __future__ import annotations

import json
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from slipbench.design.certificate import FIGURES
from slipbench.design.gains import CertifiedGains
from slipbench.design.law import Law
from slipbench.design.tolerance import SCOPE
from slipbench.errors import ArtifactError
from slipbench.io import json_text, utc_timestamp, write_text

__all__ = [
    "JSON_SCHEMA",
    "LawData",
    "load_law",
    "read_schema_json",
    "slip_error_lines",
    "write_json",
]

JSON_SCHEMA = "slipbench.law/1"


@dataclass(frozen=True, eq=False)
class LawData:
    """The deployed law's numbers (SI units) and provenance: what every exporter writes from.

    Plain data, not callable: the callable law is :class:`~slipbench.design.law.Law` (which
    :func:`load_law` reads back from the JSON form of these numbers).

    Attributes
    ----------
    vertices : (16, 4) array
        Gamma vertices, columns v_r_ref [m/s], v_l_ref [m/s], i_r [-], i_l [-].
    gains : (16, 2, 3) array
        Vertex gains ``K_j``; ``u = K e``.
    sample_time, wheel_base, max_wheel_speed : float
        T_m [s], b [m], v^M [m/s].
    provenance : dict
        Config name, ``config_sha256``, ``data_sha256``, mu, the certificate's figures, the
        slip-estimate error figures (``slip_error``: those stored in the artefact, with a
        ``summary`` line and their ``scope``; None when the artefact has none), solver, status,
        slipbench version, creation time.
    """

    vertices: NDArray
    gains: NDArray
    sample_time: float
    wheel_base: float
    max_wheel_speed: float
    provenance: dict

    @classmethod
    def from_gains(cls, gains: CertifiedGains) -> LawData:
        from slipbench import __version__

        cert = gains.certificate
        prov = {
            "config_name": gains.config_name,
            "config_sha256": gains.config_sha256,
            "data_sha256": gains.data_sha256,
            "mu": float(gains.mu),
            "certificate": {
                "passed": bool(cert.passed),
                **{k: float(getattr(cert, k)) for k in FIGURES},
            },
            "slip_error": _slip_provenance(gains.slip),
            "solver": gains.solver,
            "status": gains.status,
            "formulation": gains.spec.formulation,
            "model": gains.model,
            "slipbench_version": __version__,
            "created_utc": utc_timestamp(),
        }
        s = gains.spec
        return cls(
            np.array(gains.vertices, dtype=float),
            np.array(gains.gains, dtype=float),
            float(s.sample_time),
            float(s.wheel_base),
            float(s.max_wheel_speed),
            prov,
        )

    @property
    def v_ref_bounds(self) -> tuple[float, float]:
        return float(self.vertices[0, 0]), float(self.vertices[-1, 0])

    @property
    def slip_bounds(self) -> tuple[float, float]:
        return float(self.vertices[0, 2]), float(self.vertices[-1, 2])

    def law(self) -> Law:
        return Law(self.gains, self.vertices, self.wheel_base, self.max_wheel_speed)

    def to_json(self) -> dict:
        """The ``slipbench.law/1`` mapping (see docs/guide/export.md)."""
        return {
            "schema": JSON_SCHEMA,
            "sample_time": self.sample_time,
            "wheel_base": self.wheel_base,
            "max_wheel_speed": self.max_wheel_speed,
            "wheel_speed_ref_bounds": list(self.v_ref_bounds),
            "slip_bounds": list(self.slip_bounds),
            "vertices": self.vertices.tolist(),
            "gains": self.gains.tolist(),
            "provenance": self.provenance,
        }


def _slip_provenance(slip) -> dict | None:
    """The stored slip-estimate error figures as JSON (non-finite as null), or None."""
    if slip is None:
        return None
    return {**slip.to_json(), "summary": slip.line(), "scope": SCOPE}


def slip_error_lines(provenance: dict, width: int = 92) -> list[str]:
    """The slip-estimate error figures of ``provenance`` as lines of at most ``width``
    characters, for the comments of the C and ROS 2 exports."""
    slip = provenance.get("slip_error")
    if slip is None:
        text = (
            "Slip-estimate error figures: not stored in the artefact (written before slipbench "
            "stored them; `slipbench synth --force` adds them)."
        )
    else:
        text = f"{slip['summary'][0].upper()}{slip['summary'][1:]}; {slip['scope']}."
    return textwrap.wrap(text, width, subsequent_indent="  ", break_on_hyphens=False)


def write_json(data: LawData, out: Path, *, prefix: str) -> list[Path]:
    """Write ``<prefix>.json`` (:meth:`LawData.to_json`, read back by :func:`load_law`) into
    the directory ``out``; returns its path."""
    text = json_text(data.to_json(), indent=1) + "\n"
    return [write_text(Path(out) / f"{prefix}.json", text)]


def read_schema_json(path: Path, schema: str, what: str) -> dict:
    """The JSON object of ``path`` if its ``schema`` is ``schema``.

    Raises
    ------
    ArtifactError
        For a file that is missing or not JSON (naming it a ``what`` file), or of another schema.
    """
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        msg = f"{path}: not a readable {what} file ({exc})"
        raise ArtifactError(msg) from exc
    if not isinstance(data, dict) or data.get("schema") != schema:
        found = data.get("schema") if isinstance(data, dict) else None
        msg = f"{path}: schema {found!r}, expected {schema!r}"
        raise ArtifactError(msg)
    return data


def load_law(path: Path | str) -> Law:
    """The law of a ``slipbench.law/1`` JSON file (``slipbench export --format json``).

    Raises
    ------
    ArtifactError
        For a file that is missing, not JSON, of another schema, or with misshapen arrays.
    """
    path = Path(path)
    data = read_schema_json(path, JSON_SCHEMA, "law")
    try:
        vertices = np.asarray(data["vertices"], dtype=float)
        gains = np.asarray(data["gains"], dtype=float)
        b, vmax = float(data["wheel_base"]), float(data["max_wheel_speed"])
    except (KeyError, TypeError, ValueError) as exc:
        msg = f"{path}: missing or malformed field ({exc})"
        raise ArtifactError(msg) from exc
    if vertices.shape != (16, 4) or gains.shape != (16, 2, 3):
        msg = f"{path}: vertices {vertices.shape} and gains {gains.shape}, expected (16, 4) and "
        msg += "(16, 2, 3)"
        raise ArtifactError(msg)
    return Law(gains, vertices, b, vmax)
