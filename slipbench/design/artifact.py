"""The HDF5 gain artefact (schema ``slipbench.gains/2``; ``/1`` is still read): the file codec.

Layout
------
root attributes
    ``schema``, ``config_sha256``, ``config_yaml``, ``config_name``, ``solver``, ``status``,
    ``model``, ``solver_options`` (JSON), ``attempts`` (one solve per line),
    ``slipbench_version``, ``cvxpy_version``, ``created_utc``, the timings ``compile_s``,
    ``solve_s``, ``certificate_s``, ``total_s``, for a design robust to slip-estimate error the
    ``robust_*`` attributes of :class:`~slipbench.design.robust.RobustSynthesis` (delta, the
    synthesis cover, the S-procedure rate kappa), ``data_sha256``: the SHA-256 of the
    datasets' float64 bytes, and ``meta_sha256``: the SHA-256 of every other attribute (root,
    ``certificate``, ``fixed``, the vertices' ``columns``; see :func:`meta_sha256`), so any
    edit after writing is detected, of a number or of the provenance.  Files written before
    ``meta_sha256`` was stored are read without that check.
datasets
    ``mu`` (scalar), ``S`` (3, 3), ``P`` (3, 3), ``gains`` (N, 2, 3), ``vertices`` (N, 4) with
    attribute ``columns`` = v_r_ref, v_l_ref, i_r, i_l.
group ``certificate``
    attributes of :meth:`~slipbench.design.certificate.Certificate.to_attrs` (``passed``,
    ``lyapunov_vertex_max_eig``, ``lyapunov_interior_max_eig``, ``input_margin_min``,
    ``state_margin_min``, ``performance_max_level``, ``interior_samples``, ...) and the
    slip-estimate error figures of :data:`slipbench.design.tolerance.ATTRS`
    (``slip_error_tolerated``, ...; absent in files written before), like every attribute
    under ``meta_sha256``.
group ``fixed`` (new in ``/2``)
    the unscheduled design ``lmi_fixed``: attributes ``status``, ``reason`` and, when
    certified, ``data_sha256``; datasets ``mu``, ``S``, ``P``, ``gain`` (2, 3); subgroup
    ``certificate`` (with the same slip-estimate error figures).  A ``/1`` artefact reads with
    ``fixed = None``.

This module moves an :class:`ArtifactRecord` (plain attributes and arrays) to and from a file,
and nothing else: it knows the layout, the schema and the content hashes, not what a design is.
Writing goes to a temporary file in the target directory, is fsync'ed, then ``os.replace``-d
over the target, so a reader never sees a half-written file and an interrupted write leaves the
previous artefact intact.  Reading checks the schema, the shapes, the required attributes and
both content hashes.  The checking reader that also compares the config hash, re-runs the
certificate and builds the gains is
:meth:`slipbench.design.gains.CertifiedGains.read`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slipbench.design.model import GAMMA_COLUMNS
from slipbench.errors import ArtifactError
from slipbench.io import atomic_path, require_file

__all__ = [
    "READABLE",
    "SCHEMA",
    "ArtifactRecord",
    "FixedRecord",
    "arrays_sha256",
    "check_path",
    "data_sha256",
    "meta_sha256",
    "read_record",
    "stored_identity",
    "write_record",
]

SCHEMA = "slipbench.gains/2"
#: Schemas this reader accepts (``/1`` has no unscheduled design).
READABLE = ("slipbench.gains/1", SCHEMA)
#: Datasets of the root, in the order :func:`data_sha256` hashes them.
HASHED = ("mu", "S", "P", "gains", "vertices")
#: Root attributes that are not part of :func:`meta_sha256` (the hashes and the schema).
UNHASHED_ATTRS = ("schema", "data_sha256", "meta_sha256")
#: Root attributes a readable artefact must carry.
REQUIRED = ("config_sha256", "config_yaml", "solver", "status", "data_sha256")
_DATASETS = {"mu": (), "S": (3, 3), "P": (3, 3)}


def arrays_sha256(*arrays: Any) -> str:
    """SHA-256 over the little-endian float64 bytes of ``arrays``, in the order given.

    The one content hash of slipbench's stored numbers (the design's and the unscheduled
    design's).
    """
    h = hashlib.sha256()
    for x in arrays:
        h.update(np.ascontiguousarray(x, dtype="<f8").tobytes())
    return h.hexdigest()


def data_sha256(arrays: dict) -> str:
    """SHA-256 over the little-endian float64 bytes of mu, S, P, gains, vertices, in that order."""
    return arrays_sha256(*(arrays[key] for key in HASHED))


def _plain(value: Any) -> Any:
    """An attribute value as h5py reads it, as JSON-able plain data (bytes decoded)."""
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()] if value.dtype.kind in "OSU" else value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def meta_sha256(f) -> str:
    """SHA-256 of every attribute of the open HDF5 file ``f`` except :data:`UNHASHED_ATTRS` of
    the root: the root's, ``vertices``' and every group's (by path, then name, as read back).

    Computed from the file itself (after writing, and on reading), so the hash does not depend
    on how the writer passed the values.
    """
    items: list = []

    def add(name: str, obj) -> None:
        for key in sorted(obj.attrs):
            if not name and key in UNHASHED_ATTRS:
                continue
            items.append([name, key, _plain(obj.attrs[key])])

    add("", f)
    f.visititems(add)
    text = json.dumps(items, sort_keys=True, default=str, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True, eq=False)
class FixedRecord:
    """The group ``fixed`` of an artefact (see the module docstring).

    Attributes
    ----------
    status, reason : str
        As stored (``status`` is empty when the file has none).
    mu : float
        NaN unless ``status`` is ``certified``.
    S, P : (3, 3) arrays or None
    gain : (2, 3) array or None
    certificate : dict
        The stored certificate attributes (empty unless certified).
    """

    status: str
    reason: str = ""
    mu: float = float("nan")
    S: NDArray | None = None
    P: NDArray | None = None
    gain: NDArray | None = None
    certificate: dict = field(default_factory=dict, repr=False)

    @property
    def certified(self) -> bool:
        return self.status == "certified"

    def data_sha256(self) -> str:
        """SHA-256 of mu, S, P, gain; '' when not certified."""
        if not self.certified:
            return ""
        return arrays_sha256(self.mu, self.S, self.P, self.gain)


@dataclass(frozen=True, eq=False)
class ArtifactRecord:
    """What one artefact file holds, as plain data.

    Attributes
    ----------
    attrs : dict
        The root attributes other than ``schema`` and ``data_sha256`` (which the codec writes);
        strings and floats, written as given.  Read back, bytes are decoded to str.
    arrays : dict
        ``mu``, ``S``, ``P``, ``gains``, ``vertices`` (float64).
    certificate : dict
        The attributes of the group ``certificate``.
    fixed : FixedRecord or None
        The group ``fixed`` (None: the file has none, e.g. ``slipbench.gains/1``).
    """

    attrs: dict
    arrays: dict
    certificate: dict = field(default_factory=dict, repr=False)
    fixed: FixedRecord | None = None

    @property
    def data_sha256(self) -> str:
        return data_sha256(self.arrays)


def write_record(path: Path, record: ArtifactRecord) -> Path:
    """Write ``record`` atomically to ``path`` (see the module docstring for the layout)."""
    import h5py

    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        a = f.attrs
        a["schema"] = SCHEMA
        for key, value in record.attrs.items():
            a[key] = value
        a["data_sha256"] = record.data_sha256
        data = record.arrays
        f.create_dataset("mu", data=float(data["mu"]))
        f.create_dataset("S", data=data["S"])
        f.create_dataset("P", data=data["P"])
        f.create_dataset("gains", data=data["gains"])
        v = f.create_dataset("vertices", data=data["vertices"])
        v.attrs["columns"] = np.array(GAMMA_COLUMNS, dtype=h5py.string_dtype())
        g = f.create_group("certificate")
        for key, value in record.certificate.items():
            g.attrs[key] = value
        if record.fixed is not None:
            _write_fixed(f.create_group("fixed"), record.fixed)
        f.flush()
        a["meta_sha256"] = meta_sha256(f)
    return path


def _write_fixed(g, fixed: FixedRecord) -> None:
    g.attrs["status"] = fixed.status
    g.attrs["reason"] = fixed.reason
    if not fixed.certified:
        return
    g.attrs["data_sha256"] = fixed.data_sha256()
    g.create_dataset("mu", data=float(fixed.mu))
    g.create_dataset("S", data=fixed.S)
    g.create_dataset("P", data=fixed.P)
    g.create_dataset("gain", data=fixed.gain)
    c = g.create_group("certificate")
    for key, value in fixed.certificate.items():
        c.attrs[key] = value


def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def check_path(path: Path) -> Path:
    """``path`` if it is a file; else :class:`ArtifactError` (missing, or a directory)."""
    missing = "artefact not found (run `slipbench synth` first)"
    return require_file(path, ArtifactError, missing=missing, kind="an HDF5 artefact")


def stored_identity(path: Path) -> tuple[str, str, str]:
    """``(config_name, config_sha256, data_sha256)`` as stored in the artefact's attributes
    (nothing checked; the name is empty in artefacts written before it was stored)."""
    import h5py

    path = check_path(Path(path))
    try:
        with h5py.File(path, "r") as f:
            a = f.attrs
            name = _text(a["config_name"]) if "config_name" in a else ""
            return name, _text(a["config_sha256"]), _text(a["data_sha256"])
    except Exception as exc:  # h5py raises OSError, RuntimeError, ValueError, ... on damage
        raise ArtifactError(_unreadable(path, exc)) from exc


def _unreadable(path: Path, exc: Exception) -> str:
    """``<path>: not a readable HDF5 artefact (<h5py's first line>)``."""
    text = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
    return f"{path}: not a readable HDF5 artefact ({text})"


def read_record(path: Path) -> ArtifactRecord:
    """Read an artefact file; its schema, shapes, attributes and content hashes checked.

    Raises
    ------
    ArtifactError
        Missing, truncated or not HDF5, another schema, missing or misshapen data, missing
        attributes, or data changed after writing (a content hash that does not match).
    """
    path = check_path(Path(path))
    attrs, data, cert, fixed = _read_raw(path)
    if data_sha256(data) != attrs["data_sha256"]:
        msg = f"{path}: data changed after it was written (data_sha256 mismatch); re-run synth"
        raise ArtifactError(msg)
    record = {k: v for k, v in attrs.items() if k not in UNHASHED_ATTRS}
    return ArtifactRecord(record, data, cert, _fixed_record(path, fixed))


def _read_raw(path: Path) -> tuple[dict, dict, dict, dict | None]:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            attrs = {k: (_text(v) if isinstance(v, bytes | str) else v) for k, v in f.attrs.items()}
            schema = attrs.get("schema")
            if schema not in READABLE:
                msg = f"{path}: schema {schema!r}, expected one of {', '.join(READABLE)}"
                raise ArtifactError(msg)
            data = {}
            for key in HASHED:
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
            fixed = None
            if "fixed" in f:
                fx = f["fixed"]
                fixed = {k: _text(v) for k, v in fx.attrs.items()}
                for key in ("mu", "S", "P", "gain"):
                    if key in fx:
                        fixed[key] = np.array(fx[key][()], dtype=float)
                if "certificate" in fx:
                    fixed["certificate"] = dict(fx["certificate"].attrs)
            missing = [k for k in REQUIRED if k not in attrs]
            if missing:
                msg = f"{path}: attribute(s) {', '.join(missing)} missing"
                raise ArtifactError(msg)
            if "meta_sha256" in attrs and meta_sha256(f) != attrs["meta_sha256"]:
                msg = (
                    f"{path}: attributes changed after it was written (meta_sha256 mismatch); "
                    "re-run synth"
                )
                raise ArtifactError(msg)
    except ArtifactError:
        raise
    except Exception as exc:  # every failure to decode a damaged file (h5py raises OSError,
        # RuntimeError, ValueError, KeyError, TypeError, MemoryError, ... depending on where)
        raise ArtifactError(_unreadable(path, exc)) from exc
    return attrs, data, cert, fixed


def _fixed_record(path: Path, raw: dict | None) -> FixedRecord | None:
    """The group ``fixed``: its datasets, shapes and content hash checked when certified."""
    if raw is None:
        return None
    status, reason = raw.get("status", ""), raw.get("reason", "")
    if status != "certified":
        return FixedRecord(status, reason)
    try:
        mu, S, P, gain = float(raw["mu"]), raw["S"], raw["P"], raw["gain"]
    except KeyError as exc:
        msg = f"{path}: group 'fixed' lacks dataset {exc}"
        raise ArtifactError(msg) from None
    if (S.shape, P.shape, gain.shape) != ((3, 3), (3, 3), (2, 3)):
        msg = f"{path}: group 'fixed' has datasets of the wrong shape"
        raise ArtifactError(msg)
    fixed = FixedRecord(status, reason, mu, S, P, gain, raw.get("certificate", {}))
    if fixed.data_sha256() != raw.get("data_sha256"):
        msg = f"{path}: the unscheduled design changed after it was written; re-run synth"
        raise ArtifactError(msg)
    return fixed
