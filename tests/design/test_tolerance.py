"""The slip-estimate error figures of a certified design: what synth computes, stored in the
artefact's certificate group under its meta hash, read back, and computed on demand for an
artefact written before they were stored."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import h5py
import pytest

from slipbench.config import config_sha256, load_config
from slipbench.design import robust
from slipbench.design.gains import CertifiedGains
from slipbench.design.tolerance import ATTRS, SlipTolerance
from slipbench.errors import ArtifactError, UsageError
from slipbench.experiments.obtain import reporting_slip_error

from ..conftest import PAPER_YAML

V1 = Path(__file__).parents[1] / "data" / "paper_gains_v1.h5"


def test_the_figures_are_the_robust_modules_bounds_and_analysis(paper_analysed, paper_spec):
    g = paper_analysed
    s = g.slip
    assert (s.tolerated, s.refuted) == robust.slip_error_bounds(paper_spec, g.P, g.gains)
    # delta* is a property of (P, K_j), which the optimum of (40) does not fix: measured
    # 0.01203 here and 0.01153 with OpenBLAS's Nehalem kernels (other gains, the same mu)
    assert s.tolerated == pytest.approx(0.0120, abs=1.5e-3)
    assert s.refuted == pytest.approx(0.0125, abs=1e-6)
    assert s.analysis == robust.analyse(paper_spec, g.P, g.gains, 0.01)
    assert s.analysis.invariant
    assert 0 < s.analysis.ultimate_level < 1
    assert s.basis == "simulation.noise.slip_std"
    assert g.slip_error_tolerated == s.tolerated
    assert g.analyse(slip_error=0.01) is s.analysis  # the stored analysis at its own bound


def test_the_figures_change_neither_hash(paper_gains, paper_analysed, paper_config):
    assert paper_analysed.data_sha256 == paper_gains.data_sha256
    assert paper_analysed.config_sha256 == paper_gains.config_sha256 == config_sha256(paper_config)


def test_the_figures_round_trip_through_the_artefact(tmp_path, paper_analysed):
    path = paper_analysed.save(tmp_path / "g.h5")
    with h5py.File(path) as f:
        stored = f["certificate"].attrs
        assert set(ATTRS) <= set(stored)
        assert float(stored["slip_error_tolerated"]) == paper_analysed.slip.tolerated
        assert bool(stored["passed"])  # beside the certificate's own figures
    back = CertifiedGains.read(path)
    assert back.slip == paper_analysed.slip
    assert back.slip_error_tolerated == paper_analysed.slip.tolerated


@pytest.mark.fault
@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("slip_error_tolerated", 0.05),
        ("slip_error_refuted", float("inf")),
        ("slip_analysis_invariant", False),
        ("slip_analysis_ultimate_level", 0.5),
        ("slip_error_basis", "design.slip_estimate_error"),
    ],
)
def test_an_edited_figure_is_detected_by_the_meta_hash(tmp_path, paper_analysed, key, value):
    path = paper_analysed.save(tmp_path / "g.h5")
    with h5py.File(path, "r+") as f:
        f["certificate"].attrs[key] = value
    with pytest.raises(ArtifactError, match="meta_sha256 mismatch"):
        CertifiedGains.read(path)


@pytest.mark.fault
def test_an_incomplete_set_is_refused_in_a_file_without_meta_hash(tmp_path, paper_analysed):
    path = paper_analysed.save(tmp_path / "g.h5")
    with h5py.File(path, "r+") as f:
        del f["certificate"].attrs["slip_analysis_mu_homogeneous"]
        del f.attrs["meta_sha256"]  # as files written before the meta hash (read unchecked)
    with pytest.raises(ArtifactError, match=r"incomplete.*slip_analysis_mu_homogeneous"):
        CertifiedGains.read(path)


def test_an_artefact_without_the_figures_still_reads_and_computes_them(tmp_path, paper_gains):
    path = paper_gains.save(tmp_path / "old.h5")  # what a writer before the figures wrote
    with h5py.File(path) as f:
        assert not set(ATTRS) & set(f["certificate"].attrs)
    back = CertifiedGains.read(path)
    old = CertifiedGains.read(V1)  # slipbench.gains/1
    assert back.slip is None
    assert old.slip is None
    assert old.slip_error_tolerated == pytest.approx(0.0120, abs=1e-4)  # on demand
    assert old.slip_error_bounds[1] == pytest.approx(0.0125, abs=1e-6)


def test_analyse_is_the_robust_analysis_with_the_gains_spec(paper_gains, paper_spec):
    a = paper_gains.analyse(slip_error=0.005)
    assert a == robust.analyse(paper_spec, paper_gains.P, paper_gains.gains, 0.005)
    assert a.invariant
    assert not paper_gains.analyse(slip_error=0.02).invariant  # beyond delta*


@pytest.mark.bad_input
@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf"), "a lot", None])
def test_a_meaningless_bound_is_refused_in_one_line(paper_gains, bad):
    with pytest.raises(UsageError, match="slip_error: expected a finite number >= 0"):
        paper_gains.analyse(slip_error=bad)


def test_json_has_no_non_finite_number(paper_analysed):
    s = replace(
        paper_analysed.slip,
        refuted=math.inf,
        analysis=replace(paper_analysed.slip.analysis, invariant=False, ultimate_level=math.inf),
    )
    body = s.to_json()
    assert body["slip_error_refuted"] is None
    assert body["ultimate_level"] is None
    json.dumps(body, allow_nan=False)  # strict JSON
    assert "no counterexample found" in s.line()
    assert "not certified invariant" in s.line()
    assert SlipTolerance.from_attrs(s.to_attrs()) == s


def test_the_reporting_bound_is_the_robust_bound_else_the_simulated_noise():
    cfg = load_config(PAPER_YAML)
    assert reporting_slip_error(cfg) == (0.01, "simulation.noise.slip_std")
    quiet = load_config(PAPER_YAML, {"simulation.noise.slip_std": 0.0})
    assert reporting_slip_error(quiet) == (0.0, "simulation.noise.slip_std")
    design = SimpleNamespace(slip_estimate_error=0.008)  # the robust design's key
    robust_cfg = SimpleNamespace(design=design, simulation=cfg.simulation)
    assert reporting_slip_error(robust_cfg) == (0.008, "design.slip_estimate_error")
    design.slip_estimate_error = 0.0  # 0 = the nominal problem: back to the noise
    assert reporting_slip_error(robust_cfg) == (0.01, "simulation.noise.slip_std")
