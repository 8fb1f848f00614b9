"""Reliability of the output side (issue 25): damaged artefacts, outputs published whole,
injection into written files, unvalidated options and ``--json`` on failure.

The cases reuse the working directory, ``tree()`` and the one-line check of
:mod:`tests.cli.test_reliability`; they carry the markers ``bad_input`` and ``fault``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from slipbench.cli import main
from slipbench.config import load_config
from slipbench.design.gains import CertifiedGains
from slipbench.design.spec import DesignSpec

from . import test_reliability as rel
from .test_reliability import _check

# the fixtures of the bad-input matrix (a working directory with paper.yaml and its artefact)
good_artifact = rel.good_artifact
workdir = rel.workdir

# ----------------------------------------------------------------------------- damaged artefacts


def _zero_tail(path: Path, fraction: int = 4) -> None:
    data = bytearray(path.read_bytes())
    n = len(data) // fraction
    data[len(data) - n :] = bytes(n)
    path.write_bytes(bytes(data))


DAMAGED_ARGV = [
    ("export", ["export", "bad.h5", "--format", "c", "--out", "e"]),
    ("export-ros2", ["export", "bad.h5", "--format", "ros2", "--out", "e"]),
    ("compare-gains", ["compare", "paper.yaml", "--gains", "bad.h5", "--no-plots"]),
    ("sim-gains", ["sim", "paper.yaml", "--gains", "bad.h5", "--no-plots"]),
]


@pytest.mark.bad_input
@pytest.mark.parametrize("argv", [c[1] for c in DAMAGED_ARGV], ids=[c[0] for c in DAMAGED_ARGV])
def test_an_artefact_with_a_zeroed_tail_is_an_artefact_error(workdir, capsys, argv):
    """h5py's RuntimeError on a damaged file is the artefact error (exit 2), not internal."""
    bad = workdir / "bad.h5"
    shutil.copy(workdir / "artifacts" / "paper.h5", bad)
    _zero_tail(bad)
    _check(workdir, capsys, argv, 2, "bad.h5: not a readable HDF5 artefact")


@pytest.mark.slow
@pytest.mark.fault
@pytest.mark.parametrize(
    "argv",
    [
        ["synth", "paper.yaml"],
        ["compare", "paper.yaml", "--runs", "1", "--no-plots", "--controllers", "canudas"],
        ["export", "paper.yaml", "--out", "e"],
    ],
    ids=["synth", "compare", "export"],
)
def test_a_damaged_default_artefact_is_warned_about_and_re_solved(workdir, capsys, argv):
    """A damaged artifacts/<name>.h5 is not an error without --gains: said, re-solved, replaced."""
    target = workdir / "artifacts" / "paper.h5"
    _zero_tail(target)
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "existing artefact not reusable" in out + err
    assert "not a readable HDF5 artefact" in out + err
    spec = DesignSpec.from_config(load_config("paper.yaml"))
    assert CertifiedGains.read(target, spec=spec).certificate.passed
    assert sorted(p.name for p in target.parent.iterdir()) == ["paper.h5"]


def _flip_in_value(path: Path, value: bytes) -> None:
    """Change one character of an attribute's stored value in the file's raw bytes."""
    data = bytearray(path.read_bytes())
    at = data.find(value)
    assert at > 0, value
    data[at] = ord("X")
    path.write_bytes(bytes(data))


@pytest.mark.bad_input
@pytest.mark.parametrize("edit", ["raw-created-utc", "h5py-solver", "h5py-certificate"])
def test_an_edited_attribute_is_detected(workdir, capsys, edit):
    """Bytes of the provenance (root, certificate attributes) are covered by meta_sha256; a
    randomly damaged copy that still parses exported with exit 0 when they changed."""
    import h5py

    bad = workdir / "bad.h5"
    shutil.copy(workdir / "artifacts" / "paper.h5", bad)
    if edit == "raw-created-utc":
        with h5py.File(bad, "r") as f:
            stamp = f.attrs["created_utc"]
        _flip_in_value(bad, stamp.encode() if isinstance(stamp, str) else bytes(stamp))
    else:
        with h5py.File(bad, "a") as f:
            if edit == "h5py-solver":
                f.attrs["solver"] = "MOSEK"
            else:
                f["certificate"].attrs["interior_samples"] = 1
    _check(workdir, capsys, ["export", "bad.h5", "--out", "e"], 2, "meta_sha256 mismatch")
