"""HDF5 artefact: round trip, schema, and every way a file can be bad."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from slipbench.design.artifact import SCHEMA, data_sha256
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
