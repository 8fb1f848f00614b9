"""HDF5 artefact: round trip, schema, and every way a file can be bad."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from slipbench.design.artifact import SCHEMA, data_sha256, meta_sha256
from slipbench.design.gains import CertifiedGains
from slipbench.errors import ArtifactError, OutputError
from slipbench.io import atomic_path


@pytest.fixture
def written(tmp_path, paper_gains):
    path = tmp_path / "paper.h5"
    paper_gains.save(path)
    return path


def test_round_trip_is_exact(written, paper_result, paper_gains):
    art = CertifiedGains.read(
        written, expected_sha256=paper_gains.config_sha256, spec=paper_result.spec
    )
    assert_array_equal(art.P, paper_result.P)
    assert_array_equal(art.S, paper_result.S)
    assert_array_equal(art.gains, paper_result.gains)
    assert_array_equal(art.vertices, paper_result.vertices)
    assert art.mu == paper_result.mu
    assert art.certificate.passed
    assert art.config_yaml == paper_gains.config_yaml
    assert art.config_name == "paper"
    assert art.path == written


def test_schema_is_as_documented(written):
    with h5py.File(written) as f:
        assert f.attrs["schema"] == SCHEMA
        for key in (
            "config_sha256",
            "config_yaml",
            "solver",
            "status",
            "slipbench_version",
            "cvxpy_version",
            "created_utc",
        ):
            assert key in f.attrs
        assert f["mu"].shape == ()
        assert f["S"].shape == (3, 3)
        assert f["P"].shape == (3, 3)
        assert f["gains"].shape == (16, 2, 3)
        assert f["vertices"].shape == (16, 4)
        cols = [c.decode() if isinstance(c, bytes) else c for c in f["vertices"].attrs["columns"]]
        assert cols == ["v_r_ref", "v_l_ref", "i_r", "i_l"]
        cert = f["certificate"].attrs
        for key in (
            "passed",
            "lyapunov_vertex_max_eig",
            "lyapunov_interior_max_eig",
            "input_margin_min",
            "state_margin_min",
            "performance_max_level",
            "interior_samples",
        ):
            assert key in cert
        assert bool(cert["passed"])


def test_missing_file(tmp_path):
    with pytest.raises(ArtifactError, match="not found"):
        CertifiedGains.read(tmp_path / "nope.h5")


def test_truncated_file(written):
    data = written.read_bytes()
    written.write_bytes(data[: len(data) // 2])
    with pytest.raises(ArtifactError, match="not a readable HDF5"):
        CertifiedGains.read(written)


def test_not_hdf5(tmp_path):
    p = tmp_path / "x.h5"
    p.write_text("hello")
    with pytest.raises(ArtifactError, match="not a readable HDF5"):
        CertifiedGains.read(p)


def test_other_schema(written):
    with h5py.File(written, "a") as f:
        f.attrs["schema"] = "slipbench.gains/0"
    with pytest.raises(ArtifactError, match="schema"):
        CertifiedGains.read(written)


def test_stale_hash(written):
    with pytest.raises(ArtifactError, match="stale"):
        CertifiedGains.read(written, expected_sha256="b" * 64)


def _edit_gain(path, vertex, factor, *, rehash):
    with h5py.File(path, "a") as f:
        f["gains"][vertex, 1, 2] = f["gains"][vertex, 1, 2] * factor
        if rehash:  # a careful forger updates the content hash too
            f.attrs["data_sha256"] = data_sha256(
                {k: f[k][()] for k in ("mu", "S", "P", "gains", "vertices")}
            )


def test_any_edit_is_detected_by_the_content_hash(written):
    _edit_gain(written, 3, 1.0001, rehash=False)
    with pytest.raises(ArtifactError, match="data_sha256 mismatch"):
        CertifiedGains.read(written)


def test_edited_gains_fail_the_certificate_recheck(written, paper_result):
    _edit_gain(written, 6, 1.05, rehash=True)  # vertex 6 is where (25) is tight
    with pytest.raises(ArtifactError, match="fail the certificate on load"):
        CertifiedGains.read(written)  # checked against the config stored in the artefact
    with pytest.raises(ArtifactError, match="fail the certificate on load"):
        CertifiedGains.read(written, spec=paper_result.spec)


def test_a_stored_config_that_does_not_match_its_hash_is_rejected(written):
    with h5py.File(written, "a") as f:
        f.attrs["config_yaml"] = f.attrs["config_yaml"].replace(
            "max_wheel_speed: 2.5", "max_wheel_speed: 2.6"
        )
        f.attrs["meta_sha256"] = meta_sha256(f)  # re-hashed: the config check must catch it
    with pytest.raises(ArtifactError, match="does not match its config_sha256"):
        CertifiedGains.read(written)


def test_missing_dataset(written):
    with h5py.File(written, "a") as f:
        del f["P"]
    with pytest.raises(ArtifactError, match="'P' is missing"):
        CertifiedGains.read(written)


def test_interrupted_write_leaves_the_old_file_and_no_temp(written):
    before = written.read_bytes()

    def interrupted_write():
        with atomic_path(written) as tmp:
            tmp.write_bytes(b"partial")
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        interrupted_write()
    assert written.read_bytes() == before
    assert sorted(os.listdir(written.parent)) == [written.name]


def test_unwritable_directory(tmp_path, paper_gains):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OutputError, match="cannot write"):
        paper_gains.save(blocker / "sub" / "x.h5")


def test_written_arrays_are_float64(written):
    with h5py.File(written) as f:
        assert f["gains"].dtype == np.float64


def test_the_codec_reads_plain_data_and_checks_nothing_of_the_design(written, paper_gains):
    """read_record gives the stored numbers without a certificate run; CertifiedGains.read is
    the checking reader."""
    from slipbench.design.artifact import read_record, write_record

    rec = read_record(written)
    assert rec.attrs["config_sha256"] == paper_gains.config_sha256
    assert "schema" not in rec.attrs
    assert "data_sha256" not in rec.attrs
    assert rec.data_sha256 == paper_gains.data_sha256
    assert_array_equal(rec.arrays["gains"], paper_gains.gains)
    assert bool(rec.certificate["passed"])
    copy = write_record(written.parent / "copy.h5", rec)  # a record round-trips unchanged
    again = CertifiedGains.read(copy, spec=paper_gains.spec)
    assert again.data_sha256 == paper_gains.data_sha256
    assert again.attempts == paper_gains.attempts


def test_design_imports_no_higher_layer():
    """design/ draws on io, errors and (for the checking reader) config only; the codec on
    neither the gains nor the certificate."""
    import ast
    from pathlib import Path

    import slipbench.design

    higher = ("closedloop", "experiments", "report", "export", "cli", "api")
    for path in Path(slipbench.design.__file__).parent.glob("*.py"):
        imported = {
            node.module
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
            if isinstance(node, ast.ImportFrom) and node.module
        }
        bad = [m for m in imported if m.startswith("slipbench.") and m.split(".")[1] in higher]
        assert not bad, f"{path.name} imports {bad}"
        if path.name == "artifact.py":
            assert not {"slipbench.design.gains", "slipbench.design.certificate"} & imported
