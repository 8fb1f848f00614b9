"""End to end over the CLI: `slipbench synth` on the paper config."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from slipbench.cli import main

from ..conftest import PAPER_YAML, ROOT


def run(capsys, *args):
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def test_synth_then_up_to_date_then_force_with_override(tmp_path, capsys):
    out = tmp_path / "paper.h5"
    rc, text, err = run(capsys, "synth", PAPER_YAML, "--out", out)
    assert rc == 0, err
    mu = float(re.search(r"mu = ([0-9.]+)", text).group(1))
    assert mu == pytest.approx(147.673, rel=1e-3)
    assert "status optimal" in text
    assert "certificate: PASSED" in text
    assert f"wrote {out}" in text
    assert err == ""
    stamp = out.stat().st_mtime_ns

    rc, text, _ = run(capsys, "synth", PAPER_YAML, "--out", out)
    assert rc == 0
    assert "up to date" in text
    assert "no solve" in text
    assert out.stat().st_mtime_ns == stamp

    r5 = tmp_path / "r5.h5"
    rc, text, _ = run(
        capsys, "synth", PAPER_YAML, "--force", "--out", r5, "--set", "design.R=[5,5]"
    )
    assert rc == 0
    mu5 = float(re.search(r"mu = ([0-9.]+)", text).group(1))
    assert mu5 < mu
    with h5py.File(r5) as f:
        stored = yaml.safe_load(f.attrs["config_yaml"])
        assert bool(f["certificate"].attrs["passed"])
    assert stored["design"]["R"] == [[5.0, 0.0], [0.0, 5.0]]


def test_stale_artefact_is_resolved_again(tmp_path, capsys):
    out = tmp_path / "p.h5"
    assert run(capsys, "synth", PAPER_YAML, "--out", out)[0] == 0
    rc, text, _ = run(capsys, "synth", PAPER_YAML, "--out", out, "--set", "design.R=[5,5]")
    assert rc == 0
    assert "existing artefact not reusable" in text
    assert "stale" in text


def test_help_explains_units(capsys):
    rc, text, _ = run(capsys, "synth", "--help")
    assert rc == 0
    assert "m/s" in text
    assert "--set" in text


def test_console_script_end_to_end(tmp_path):
    """The installed `slipbench` script, in a fresh process, in another working directory."""
    exe = shutil.which("slipbench", path=str(Path(sys.executable).parent))
    assert exe is not None
    shutil.copy(PAPER_YAML, tmp_path / "paper.yaml")
    proc = subprocess.run(
        [exe, "synth", "paper.yaml"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    with h5py.File(tmp_path / "artifacts" / "paper.h5") as f:
        assert f.attrs["status"] == "optimal"
        gains = f["gains"][()]
    assert np.all(np.isfinite(gains))
    assert ROOT.exists()
