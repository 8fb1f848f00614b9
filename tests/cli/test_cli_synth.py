"""End to end over the CLI: `slipbench synth` on the paper config."""

from __future__ import annotations

import json
import re
import shutil
import sys
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose

from slipbench.config import load_config
from slipbench.design import robust
from slipbench.design.gains import CertifiedGains, FixedDesign
from slipbench.experiments.slip_range import range_warning

from ..conftest import PAPER_YAML, ROOT, run_child, run_cli


def test_synth_then_up_to_date_then_force_with_override(tmp_path, capsys):
    out = tmp_path / "paper.h5"
    rc, text, err = run_cli(capsys, "synth", PAPER_YAML, "--out", out)
    assert rc == 0, err
    mu = float(re.search(r"mu = ([0-9.]+)", text).group(1))
    assert mu == pytest.approx(147.673, rel=1e-3)
    assert "status optimal" in text
    assert "certificate: PASSED" in text
    assert f"wrote {out}" in text
    assert err == f"slipbench: warning: {range_warning(load_config(PAPER_YAML))}\n"
    stamp = out.stat().st_mtime_ns

    rc, text, _ = run_cli(capsys, "synth", PAPER_YAML, "--out", out)
    assert rc == 0
    assert "up to date" in text
    assert "no solve" in text
    assert out.stat().st_mtime_ns == stamp

    r5 = tmp_path / "r5.h5"
    rc, text, _ = run_cli(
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
    assert run_cli(capsys, "synth", PAPER_YAML, "--out", out)[0] == 0
    rc, text, _ = run_cli(capsys, "synth", PAPER_YAML, "--out", out, "--set", "design.R=[5,5]")
    assert rc == 0
    assert "existing artefact not reusable" in text
    assert "stale" in text


@pytest.mark.slow
def test_synth_reports_the_slip_error_figures_of_robust(tmp_path, capsys):
    out = tmp_path / "p.h5"
    rc, text, err = run_cli(capsys, "synth", PAPER_YAML, "--out", out, "--json")
    assert rc == 0, err
    body = json.loads(text)
    g = CertifiedGains.read(out)
    tolerated, refuted = robust.slip_error_bounds(g.spec, g.P, g.gains)
    analysis = robust.analyse(g.spec, g.P, g.gains, 0.01)  # simulation.noise.slip_std
    assert body["slip_error_tolerated"] == tolerated
    assert body["slip_error_refuted"] == refuted
    assert body["analysis_slip_error"] == 0.01
    assert body["ultimate_level"] == analysis.ultimate_level
    assert body["mu_homogeneous"] == analysis.mu_homogeneous
    assert body["slip_analysis"]["analysis_basis"] == "simulation.noise.slip_std"
    assert body["slip_analysis"]["invariant"] is True
    assert body["fixed_slip_analysis"] is None  # lmi_fixed is infeasible on the paper config


def test_synth_prints_the_slip_error_figures_after_the_certificate(tmp_path, capsys):
    out = tmp_path / "p.h5"
    rc, text, err = run_cli(capsys, "synth", PAPER_YAML, "--out", out)
    assert rc == 0, err
    g = CertifiedGains.read(out)
    s = g.slip
    line = next(x for x in text.splitlines() if "slip-estimate error tolerated:" in x)
    assert f"delta* = {s.tolerated:.4g} (refuted at {s.refuted:.4g})" in line
    assert "at delta_a = 0.01 (simulation.noise.slip_std): E(P) invariant" in line
    assert f"ultimate level r^2 = {s.analysis.ultimate_level:.4g}" in line
    assert text.index("certificate: PASSED") < text.index(line)
    assert "LPV model (14) with a bounded estimate error" in text
    assert "not for the nonlinear plant" in text
    heads = ("slip error", "E(P) at", "r^2 at", "mu' at")
    rows = [x for x in text.splitlines() if x.strip().startswith(heads)]
    assert len(rows) == 5
    assert all(x.rstrip().endswith("info") for x in rows)  # information, not a claim


def test_an_artefact_without_the_figures_says_so(tmp_path, capsys, paper_gains):
    out = tmp_path / "old.h5"
    replace(paper_gains, fixed=FixedDesign("infeasible", "as solved")).save(out)  # no figures
    rc, text, err = run_cli(capsys, "synth", PAPER_YAML, "--out", out)
    assert rc == 0, err
    assert "up to date" in text
    assert "slip-estimate error tolerated: not stored in this artefact" in text
    rc, text, err = run_cli(capsys, "synth", PAPER_YAML, "--out", out, "--json")
    body = json.loads(text)
    assert body["slip_analysis"] is None
    assert body["slip_error_tolerated"] is None
    assert body["ultimate_level"] is None


def test_the_paper_range_excluding_zero_is_warned_on_stderr_and_in_the_json(tmp_path, capsys):
    """issue 32: the paper's design.slip [0.1, 0.3] excludes 0; the warning names the key and
    the checked range containing 0, once, on stderr and in --json, solved or up to date."""
    out = tmp_path / "p.h5"
    for _ in range(2):  # solved, then up to date: warned both times
        rc, text, err = run_cli(capsys, "synth", PAPER_YAML, "--out", out, "--json")
        assert rc == 0, err
        (line,) = err.splitlines()
        assert line.startswith("slipbench: warning: design.slip [0.1, 0.3] excludes 0: ")
        assert "--set design.slip=[0,0.25] certifies for this design (mu 119.03;" in line
        assert json.loads(text)["warnings"] == [line.removeprefix("slipbench: warning: ")]


@pytest.mark.slow
def test_a_braking_range_certifies_over_the_cli_without_a_warning(tmp_path, capsys):
    """issue 32: design.slip = [-0.1, 0.2] (braking to 10 %) is no longer refused: it is solved
    and certified, and, containing 0, not warned about."""
    out = tmp_path / "b.h5"
    argv = ["synth", PAPER_YAML, "--out", out, "--set", "design.slip=[-0.1, 0.2]", "--json"]
    rc, text, err = run_cli(capsys, *argv)
    assert rc == 0, err
    assert err == ""
    body = json.loads(text)
    assert body["status"] == "certified"
    assert body["certificate"]["passed"] is True
    assert body["mu"] == pytest.approx(132.575, rel=1e-3)
    assert body["warnings"] == []
    assert_allclose(CertifiedGains.read(out).spec.slip_bounds, [-0.1, 0.2], rtol=0, atol=0)


def test_help_explains_units(capsys):
    rc, text, _ = run_cli(capsys, "synth", "--help")
    assert rc == 0
    assert "m/s" in text
    assert "--set" in text


def test_console_script_end_to_end(tmp_path):
    """The installed `slipbench` script, in a fresh process, in another working directory."""
    exe = shutil.which("slipbench", path=str(Path(sys.executable).parent))
    assert exe is not None
    shutil.copy(PAPER_YAML, tmp_path / "paper.yaml")
    proc = run_child(
        [exe, "synth", "paper.yaml"],
        cwd=tmp_path,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    with h5py.File(tmp_path / "artifacts" / "paper.h5") as f:
        assert f.attrs["status"] == "optimal"
        gains = f["gains"][()]
    assert np.all(np.isfinite(gains))
    assert ROOT.exists()


_QUICK = ["--runs", "1", "--controllers", "canudas", "--no-plots", "--no-html"]
_VERBOSE = "design.solver_options={verbose: true}"


@pytest.mark.parametrize(
    ("command", "sets", "code", "status", "banner"),
    [
        (["synth", "--no-advice"], [_VERBOSE], 0, "certified", "Clarabel.rs"),
        (  # SCS prints from C (printf), and fails here: the failure's JSON object alone too
            ["synth", "--no-advice"],
            ["design.solver=scs", "design.solver_options={verbose: true, max_iters: 50}"],
            3,
            "solver_failed",
            "SCS v",
        ),
        # the commands that solve for their gains first
        (["compare", *_QUICK], [_VERBOSE, "simulation.engine=numpy"], 0, None, "Clarabel.rs"),
        (
            ["margins", *_QUICK, "--axes", "delay"],
            [_VERBOSE, "simulation.engine=numpy"],
            0,
            None,
            "Clarabel.rs",
        ),
    ],
    ids=["synth-certified", "synth-scs-failed", "compare", "margins"],
)
def test_with_json_stdout_is_only_the_json_object_even_with_a_verbose_solver(
    tmp_path, command, sets, code, status, banner
):
    """Issue 36: the solver's log (Rust, C, cvxpy's Python) went to stdout before the JSON."""
    import os

    shutil.copy(PAPER_YAML, tmp_path / "paper.yaml")
    argv = [sys.executable, "-m", "slipbench", command[0], "paper.yaml", *command[1:], "--json"]
    for item in sets:
        argv += ["--set", item]
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    proc = run_child(
        argv,
        cwd=tmp_path,
        timeout=300,
        env={**os.environ, "PYTHONPATH": path},  # this tree's slipbench
    )
    assert proc.returncode == code, proc.stderr[-2000:]
    body = json.loads(proc.stdout)  # nothing else on stdout
    assert banner in proc.stderr  # the log went to stderr
    assert "(CVXPY)" in proc.stderr
    if status is not None:
        assert body["status"] == status
        assert all("verbose=True" in a for a in body["attempts"])
