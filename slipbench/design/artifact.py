"""The HDF5 gain artefact (schema ``slipbench.gains/2``; ``/1`` is still read): atomic write,
checked read.

Layout
------
root attributes
    ``schema``, ``config_sha256``, ``config_yaml``, ``config_name``, ``solver``, ``status``,
    ``model``, ``solver_options`` (JSON), ``attempts`` (one solve per line),
    ``slipbench_version``, ``cvxpy_version``, ``created_utc``, the timings ``compile_s``,
    ``solve_s``, ``certificate_s``, ``total_s``, and ``data_sha256``: the SHA-256 of the
    datasets' float64 bytes, so any edit after writing is detected.
datasets
    ``mu`` (scalar), ``S`` (3, 3), ``P`` (3, 3), ``gains`` (N, 2, 3), ``vertices`` (N, 4) with
    attribute ``columns`` = v_r_ref, v_l_ref, i_r, i_l.
group ``certificate``
    attributes of :meth:`~slipbench.design.certificate.Certificate.to_attrs` (``passed``,
    ``lyapunov_vertex_max_eig``, ``lyapunov_interior_max_eig``, ``input_margin_min``,
    ``state_margin_min``, ``performance_max_level``, ``interior_samples``, ...).
group ``fixed`` (new in ``/2``)
    the unscheduled design ``lmi_fixed``: attributes ``status``, ``reason`` and, when
    certified, ``data_sha256``; datasets ``mu``, ``S``, ``P``, ``gain`` (2, 3); subgroup
    ``certificate``.  A ``/1`` artefact reads with ``fixed = None``.

Writing goes to a temporary file in the target directory, is fsync'ed, then ``os.replace``-d
over the target, so a reader never sees a half-written file and an interrupted write leaves the
previous artefact intact.  Reading checks the schema, the data hash and, when asked, the config
hash, and re-runs the certificate on the stored gains, so an edited file is rejected.  Both
directions
work on :class:`~slipbench.design.gains.CertifiedGains`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from slipbench.design.certificate import certify
from slipbench.design.gains import CertifiedGains, FixedDesign, Timings, data_sha256
from slipbench.design.model import GAMMA_COLUMNS
from slipbench.design.spec import DesignSpec
from slipbench.errors import ArtifactError, DesignError
from slipbench.io import atomic_path, require_file

__all__ = ["SCHEMA", "data_sha256", "read_artifact", "stored_identity", "write_artifact"]

SCHEMA = "slipbench.gains/2"
#: Schemas this reader accepts (``/1`` has no unscheduled design).
READABLE = ("slipbench.gains/1", SCHEMA)
_DATASETS = {"mu": (), "S": (3, 3), "P": (3, 3)}
_TIMINGS = ("compile_s", "solve_s", "certificate_s", "total_s")


def write_artifact(path: Path, gains: CertifiedGains) -> Path:
    """Write ``gains`` atomically to ``path`` (see the module docstring for the layout)."""
    import cvxpy  # only for its version string
    import h5py

    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        a = f.attrs
        a["schema"] = SCHEMA
        a["config_sha256"] = gains.config_sha256
        a["config_yaml"] = gains.config_yaml
        a["config_name"] = gains.config_name
        a["solver"] = gains.solver
        a["status"] = gains.status
        a["model"] = gains.model
        a["slipbench_version"] = gains.slipbench_version
        a["cvxpy_version"] = cvxpy.__version__
        a["created_utc"] = gains.created_utc
        for key in _TIMINGS:
            a[key] = float(getattr(gains.timings, key))
        a["solver_options"] = json.dumps(gains.solver_options, sort_keys=True)
        a["attempts"] = "\n".join(gains.attempts)
        a["data_sha256"] = gains.data_sha256
        f.create_dataset("mu", data=float(gains.mu))
        f.create_dataset("S", data=gains.S)
        f.create_dataset("P", data=gains.P)
        f.create_dataset("gains", data=gains.gains)
        v = f.create_dataset("vertices", data=gains.vertices)
        v.attrs["columns"] = np.array(GAMMA_COLUMNS, dtype=h5py.string_dtype())
        g = f.create_group("certificate")
        for key, value in gains.certificate.to_attrs().items():
            g.attrs[key] = value
        if gains.fixed is not None:
            _write_fixed(f.create_group("fixed"), gains.fixed)
    return path


def _write_fixed(g, fixed: FixedDesign) -> None:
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
    for key, value in fixed.certificate.to_attrs().items():
        c.attrs[key] = value


def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _check_path(path: Path) -> None:
    missing = "artefact not found (run `slipbench synth` first)"
    require_file(path, ArtifactError, missing=missing, kind="an HDF5 artefact")


def stored_identity(path: Path) -> tuple[str, str, str]:
    """``(config_name, config_sha256, data_sha256)`` as stored in the artefact's attributes
    (nothing checked; the name is empty in artefacts written before it was stored)."""
    import h5py

    path = Path(path)
    _check_path(path)
    try:
        with h5py.File(path, "r") as f:
            a = f.attrs
            name = _text(a["config_name"]) if "config_name" in a else ""
            return name, _text(a["config_sha256"]), _text(a["data_sha256"])
    except (OSError, KeyError) as exc:
        msg = f"{path}: not a readable HDF5 artefact ({str(exc).splitlines()[0]})"
        raise ArtifactError(msg) from exc


def _read_raw(path: Path) -> tuple[dict, dict, dict]:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            attrs = {k: (_text(v) if isinstance(v, bytes | str) else v) for k, v in f.attrs.items()}
            schema = attrs.get("schema")
            if schema not in READABLE:
                msg = f"{path}: schema {schema!r}, expected one of {', '.join(READABLE)}"
                raise ArtifactError(msg)
            data = {}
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
            if "fixed" in f:
                fx = f["fixed"]
                fixed = {k: _text(v) for k, v in fx.attrs.items()}
                for key in ("mu", "S", "P", "gain"):
                    if key in fx:
                        fixed[key] = np.array(fx[key][()], dtype=float)
                data["fixed"] = fixed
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
    return attrs, data, cert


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


def read_artifact(
    path: Path,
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
        The design to check against; by default the config stored in the artefact (whose hash
        must match).  The certificate is recomputed from the stored P, mu and gains
        (milliseconds) and must pass: an edited file is rejected.

    Raises
    ------
    ArtifactError
        Missing, truncated or not HDF5, another schema, missing or misshapen data, stale hash,
        or a failed re-check.
    """
    path = Path(path)
    _check_path(path)
    attrs, data, _ = _read_raw(path)
    if data_sha256(data) != attrs["data_sha256"]:
        msg = f"{path}: data changed after it was written (data_sha256 mismatch); re-run synth"
        raise ArtifactError(msg)
    if expected_sha256 is not None and attrs["config_sha256"] != expected_sha256:
        msg = (
            f"{path}: stale artefact: its config_sha256 {attrs['config_sha256'][:12]}... differs "
            f"from the config's {expected_sha256[:12]}... (re-run `slipbench synth --force`)"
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
    fixed = _read_fixed(path, spec, data.get("fixed")) if "fixed" in data else None
    return CertifiedGains(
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
        fixed=fixed,
    )


def _read_fixed(path: Path, spec: DesignSpec, raw: dict) -> FixedDesign:
    """The stored unscheduled design, its hash and certificate checked again."""
    status, reason = raw.get("status", ""), raw.get("reason", "")
    if status != "certified":
        return FixedDesign(status or "unknown", reason)
    try:
        mu, S, P, gain = float(raw["mu"]), raw["S"], raw["P"], raw["gain"]
    except KeyError as exc:
        msg = f"{path}: group 'fixed' lacks dataset {exc}"
        raise ArtifactError(msg) from None
    if (S.shape, P.shape, gain.shape) != ((3, 3), (3, 3), (2, 3)):
        msg = f"{path}: group 'fixed' has datasets of the wrong shape"
        raise ArtifactError(msg)
    fixed = FixedDesign("certified", "", mu, P, S, gain)
    if fixed.data_sha256() != raw.get("data_sha256"):
        msg = f"{path}: the unscheduled design changed after it was written; re-run synth"
        raise ArtifactError(msg)
    recheck = certify(spec, P, mu, fixed.gains(len(spec.vertices)))
    if not recheck.passed:
        msg = f"{path}: the stored unscheduled gain fails the certificate ({recheck.failures[0]})"
        raise ArtifactError(msg)
    return FixedDesign("certified", "", mu, P, S, gain, recheck)
