"""The HDF5 gain artefact (schema ``slipbench.gains/1``): atomic write, checked read.

Layout
------
root attributes
    ``schema``, ``config_sha256``, ``config_yaml``, ``solver``, ``status``, ``model``,
    ``slipbench_version``, ``cvxpy_version``, ``created_utc``, the timings ``compile_s``,
    ``solve_s``, ``certificate_s``, ``total_s``, and ``data_sha256``: the SHA-256 of the
    datasets' float64 bytes, so any edit after writing is detected.
datasets
    ``mu`` (scalar), ``S`` (3, 3), ``P`` (3, 3), ``gains`` (N, 2, 3), ``vertices`` (N, 4) with
    attribute ``columns`` = v_r_ref, v_l_ref, i_r, i_l.
group ``certificate``
    attributes of :meth:`slipbench.design.certificate.Certificate.to_attrs` (``passed``,
    ``lyapunov_vertex_max_eig``, ``lyapunov_interior_max_eig``, ``input_margin_min``,
    ``state_margin_min``, ``performance_max_level``, ``interior_samples``, ...).

Writing goes to a temporary file in the target directory, is fsync'ed, then ``os.replace``-d
over the target, so a reader never sees a half-written file and an interrupted write leaves the
previous artefact intact.  Reading checks the schema and, when asked, the config hash, and
re-runs the certificate on the stored gains, so an edited file is rejected.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from slipbench import __version__
from slipbench.design.certificate import Certificate, certify
from slipbench.design.model import GAMMA_COLUMNS
from slipbench.design.spec import DesignSpec
from slipbench.errors import ArtifactError
from slipbench.io import atomic_path

__all__ = [
    "SCHEMA",
    "GainArtifact",
    "read_artifact",
    "write_artifact",
]

SCHEMA = "slipbench.gains/1"
_DATASETS = {"mu": (), "S": (3, 3), "P": (3, 3)}


@dataclass(frozen=True, eq=False)
class GainArtifact:
    """The content of a gain artefact, as read back.

    ``recheck`` is the certificate recomputed on load (None when no spec was given).
    """

    path: Path
    mu: float
    S: NDArray
    P: NDArray
    gains: NDArray
    vertices: NDArray
    config_sha256: str
    config_yaml: str
    solver: str
    status: str
    model: str
    created_utc: str
    attrs: dict = field(repr=False)
    certificate: dict = field(repr=False)
    recheck: Certificate | None = field(default=None, repr=False)


_HASHED = ("mu", "S", "P", "gains", "vertices")


def data_sha256(arrays: dict) -> str:
    """SHA-256 over the little-endian float64 bytes of the datasets, in a fixed order."""
    h = hashlib.sha256()
    for key in _HASHED:
        h.update(np.ascontiguousarray(arrays[key], dtype="<f8").tobytes())
    return h.hexdigest()


def write_artifact(path: Path, result, config_sha256: str, config_yaml: str) -> Path:
    """Write a :class:`~slipbench.design.synthesis.SynthesisResult` atomically to ``path``."""
    import cvxpy  # only for its version string
    import h5py

    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        a = f.attrs
        a["schema"] = SCHEMA
        a["config_sha256"] = config_sha256
        a["config_yaml"] = config_yaml
        a["solver"] = result.solver
        a["status"] = result.status
        a["model"] = result.spec.model
        a["slipbench_version"] = __version__
        a["cvxpy_version"] = cvxpy.__version__
        a["created_utc"] = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        for key in ("compile_s", "solve_s", "certificate_s", "total_s"):
            a[key] = float(getattr(result, key))
        arrays = {
            "mu": float(result.mu),
            "S": result.S,
            "P": result.P,
            "gains": result.gains,
            "vertices": result.vertices,
        }
        a["data_sha256"] = data_sha256(arrays)
        f.create_dataset("mu", data=float(result.mu))
        f.create_dataset("S", data=result.S)
        f.create_dataset("P", data=result.P)
        f.create_dataset("gains", data=result.gains)
        v = f.create_dataset("vertices", data=result.vertices)
        v.attrs["columns"] = np.array(GAMMA_COLUMNS, dtype=h5py.string_dtype())
        g = f.create_group("certificate")
        for key, value in result.certificate.to_attrs().items():
            g.attrs[key] = value
    return path


def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def read_artifact(
    path: Path,
    *,
    expected_sha256: str | None = None,
    spec: DesignSpec | None = None,
) -> GainArtifact:
    """Read and check a gain artefact.

    Parameters
    ----------
    path : Path
        The ``.h5`` file.
    expected_sha256 : str, optional
        The config hash the artefact must carry; a different one means it is stale.
    spec : DesignSpec, optional
        When given, the certificate is recomputed from the stored P, mu and gains (milliseconds)
        and must pass: an edited file is rejected.

    Raises
    ------
    ArtifactError
        Missing, truncated or not HDF5, another schema, missing or misshapen data, stale hash,
        or a failed re-check.
    """
    import h5py

    path = Path(path)
    if not path.exists():
        msg = f"{path}: artefact not found (run `slipbench synth` first)"
        raise ArtifactError(msg)
    if path.is_dir():
        msg = f"{path}: is a directory, expected an HDF5 artefact"
        raise ArtifactError(msg)
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: (_text(v) if isinstance(v, bytes | str) else v) for k, v in f.attrs.items()}
            schema = attrs.get("schema")
            if schema != SCHEMA:
                msg = f"{path}: schema {schema!r}, expected {SCHEMA!r}"
                raise ArtifactError(msg)
            data = {}
            n = None
            for key in ("mu", "S", "P", "gains", "vertices"):
                if key not in f:
                    msg = f"{path}: dataset {key!r} is missing"
                    raise ArtifactError(msg)
                data[key] = np.array(f[key][()], dtype=float)
            n = data["gains"].shape[0] if data["gains"].ndim == 3 else None
            shapes = dict(_DATASETS, gains=(n, 2, 3), vertices=(n, 4))
            for key, shape in shapes.items():
                if n is None or data[key].shape != shape:
                    msg = f"{path}: dataset {key!r} has shape {data[key].shape}, expected {shape}"
                    raise ArtifactError(msg)
            cert = dict(f["certificate"].attrs) if "certificate" in f else {}
            missing = [
                k
                for k in ("config_sha256", "config_yaml", "solver", "status", "data_sha256")
                if k not in attrs
            ]
            if missing:
                msg = f"{path}: attribute(s) {', '.join(missing)} missing"
                raise ArtifactError(msg)
    except ArtifactError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as exc:
        msg = f"{path}: not a readable HDF5 artefact ({str(exc).splitlines()[0]})"
        raise ArtifactError(msg) from exc

    if data_sha256(data) != attrs["data_sha256"]:
        msg = f"{path}: data changed after it was written (data_sha256 mismatch); re-run synth"
        raise ArtifactError(msg)
    if expected_sha256 is not None and attrs["config_sha256"] != expected_sha256:
        msg = (
            f"{path}: stale artefact: its config_sha256 {attrs['config_sha256'][:12]}... differs "
            f"from the config's {expected_sha256[:12]}... (re-run `slipbench synth --force`)"
        )
        raise ArtifactError(msg)
    recheck = None
    if spec is not None:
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
    return GainArtifact(
        path=path,
        mu=float(data["mu"]),
        S=data["S"],
        P=data["P"],
        gains=data["gains"],
        vertices=data["vertices"],
        config_sha256=attrs["config_sha256"],
        config_yaml=attrs["config_yaml"],
        solver=attrs["solver"],
        status=attrs["status"],
        model=str(attrs.get("model", "paper")),
        created_utc=str(attrs.get("created_utc", "")),
        attrs=attrs,
        certificate=cert,
        recheck=recheck,
    )
