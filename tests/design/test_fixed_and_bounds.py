"""The unscheduled design (lmi_fixed), the lower input bound, and reading old artefacts."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import slipbench
from slipbench.design import robust
from slipbench.design.artifact import SCHEMA
from slipbench.design.certificate import certify
from slipbench.design.gains import CertifiedGains
from slipbench.design.spec import DesignSpec
from slipbench.errors import ArtifactError, DesignRefused

from ..conftest import PAPER_YAML

V1 = Path(__file__).parents[1] / "data" / "paper_gains_v1.h5"
#: A narrower Gamma where one gain for every vertex is feasible (on the paper's it is not).
NARROW = {"design.slip": [0.1, 0.15]}


@pytest.fixture(scope="module")
def narrow():
    return slipbench.synthesize(slipbench.load_config(PAPER_YAML, NARROW))


def test_the_fixed_design_is_certified_with_its_constant_gain_and_costs_more(narrow):
    fixed = narrow.fixed
    assert fixed.certified, fixed.reason
    gains = fixed.gains(16)
    assert np.ptp(gains, axis=0).max() == 0.0  # one gain for all vertices
    assert certify(narrow.spec, fixed.P, fixed.mu, gains).passed  # an independent re-check
    assert fixed.mu >= narrow.mu * (1 - 1e-6)  # the scheduled problem can use the fixed gain


def test_on_the_paper_config_the_fixed_design_is_infeasible_and_compare_says_so(
    workdir, paper_synth
):
    gains = paper_synth
    assert gains.fixed.status == "infeasible"
    res = slipbench.compare(PAPER_YAML, runs=2, controllers=["adaptive", "lmi_fixed"])
    assert list(res.summaries) == ["adaptive"]
    assert "infeasible" in res.left_out["lmi_fixed"]
    with pytest.raises(slipbench.SlipbenchError, match="lmi_fixed: the artefact has no certified"):
        slipbench.compare(PAPER_YAML, runs=2, controllers=["lmi_fixed"])


def test_lmi_fixed_runs_the_constant_gain(workdir, narrow):
    cfg = slipbench.load_config(PAPER_YAML, NARROW)
    res = slipbench.compare(cfg, narrow, runs=3, controllers=["lmi_fixed"])
    tr = res.traces["lmi_fixed"]
    K = narrow.fixed.gain
    assert_allclose(tr.u[:, 0], tr.e_meas[:, 0] @ K.T, rtol=1e-12, atol=1e-14)


def test_the_artefact_keeps_the_fixed_design_and_reads_it_back(tmp_path, narrow):
    path = narrow.save(tmp_path / "g.h5")
    with h5py.File(path) as f:
        assert f.attrs["schema"] == SCHEMA == "slipbench.gains/2"
        assert f["fixed"].attrs["status"] == "certified"
        assert f["fixed/gain"].shape == (2, 3)
    back = CertifiedGains.read(path)
    assert_array_equal(back.fixed.gain, narrow.fixed.gain)
    assert back.fixed.mu == narrow.fixed.mu
    assert back.fixed.certificate.passed
    with h5py.File(path, "a") as f:
        f["fixed/gain"][0, 0] += 1e-3
    with pytest.raises(ArtifactError, match="unscheduled design changed"):
        CertifiedGains.read(path)


def test_the_fixed_design_gets_its_own_slip_error_figures_and_keeps_them(tmp_path, narrow):
    fixed = narrow.fixed
    K = fixed.gains(16)
    assert fixed.slip is not None
    bounds = robust.slip_error_bounds(narrow.spec, fixed.P, K)
    assert (fixed.slip.tolerated, fixed.slip.refuted) == bounds
    assert fixed.slip.analysis == robust.analyse(narrow.spec, fixed.P, K, 0.01)
    assert fixed.analyse(narrow.spec, 0.004) == robust.analyse(narrow.spec, fixed.P, K, 0.004)
    assert fixed.slip.tolerated != narrow.slip.tolerated  # its own P and gain, not the scheduled
    path = narrow.save(tmp_path / "g.h5")
    with h5py.File(path) as f:
        assert float(f["fixed/certificate"].attrs["slip_error_tolerated"]) == bounds[0]
    back = CertifiedGains.read(path)
    assert back.fixed.slip == fixed.slip
    assert back.slip == narrow.slip
    with h5py.File(path, "a") as f:
        f["fixed/certificate"].attrs["slip_error_tolerated"] = 0.04
    with pytest.raises(ArtifactError, match="meta_sha256 mismatch"):
        CertifiedGains.read(path)


def test_a_schema_1_artefact_still_reads(workdir):
    old = CertifiedGains.read(V1)
    assert old.fixed is None
    assert old.certificate.passed
    cfg = slipbench.load_config(PAPER_YAML)
    assert old.config_sha256 == slipbench.synthesize(cfg).config_sha256  # new keys: same hash
    res = slipbench.compare(cfg, V1, runs=2, controllers=["adaptive", "lmi_fixed"])
    assert "before slipbench.gains/2" in res.left_out["lmi_fixed"]


def test_both_input_bounds_on_the_paper_config_certify_the_lower_margin():
    cfg = slipbench.load_config(PAPER_YAML, {"design.input_bounds": "both"})
    spec = DesignSpec.from_config(cfg)
    # the paper's Gamma: eta_lower = 0.4/0.9 = 0.444 > eta_bar = 0.357, so (35) is unchanged
    assert spec.input_margin == pytest.approx(spec.eta_bar)
    gains = slipbench.synthesize(cfg)
    assert gains.certificate.passed
    assert gains.certificate.input_lower_margin_min >= 0.0


def test_a_tighter_lower_bound_changes_the_design_and_is_certified():
    over = {"design.input_bounds": "both", "robot.min_wheel_speed": 0.12}
    cfg = slipbench.load_config(PAPER_YAML, over)
    spec = DesignSpec.from_config(cfg)
    assert spec.input_margin == pytest.approx(0.4 / 0.9 - 0.12)  # below eta_bar 0.357
    gains = slipbench.synthesize(cfg)
    upper = slipbench.synthesize(slipbench.load_config(PAPER_YAML, {"robot.min_wheel_speed": 0.12}))
    assert gains.certificate.input_lower_margin_min >= -1e-6 * spec.max_wheel_speed
    assert upper.certificate.input_lower_margin_min < 0  # information only without "both"
    assert gains.mu >= upper.mu * (1 - 1e-6)  # a tighter constraint cannot lower the bound
    # the certificate enforces the lower bound: the upper-only gains fail it under "both"
    assert not certify(spec, upper.P, upper.mu, upper.gains).passed


def test_a_lower_margin_at_or_below_zero_is_refused_before_solving():
    cfg = slipbench.load_config(
        PAPER_YAML, {"design.input_bounds": "both", "robot.min_wheel_speed": 0.4 / 0.9}
    )
    with pytest.raises(DesignRefused, match="lower margin"):
        DesignSpec.from_config(cfg)
