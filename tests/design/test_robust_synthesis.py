"""The robust problem (40) under a slip-estimate error bound ``design.slip_estimate_error``:
exact slip unchanged, the paper config certified at delta = 0.01, and the certificate's robust
rows able to fail (the robust LMIs' data: test_formulation.py)."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from slipbench.config import config_sha256, dump_yaml, load_config
from slipbench.design import robust as rb
from slipbench.design.artifact import stored_identity
from slipbench.design.certificate import DENSE_SAMPLES, certify
from slipbench.design.gains import CertifiedGains
from slipbench.design.spec import DesignSpec
from slipbench.design.synthesis import synthesize
from slipbench.errors import ArtifactError, DesignRefused

from ..conftest import PAPER_YAML, ROOT

V1 = Path(__file__).parents[1] / "data" / "paper_gains_v1.h5"
DELTA = 0.01


def _spec(delta: float, *more: str) -> DesignSpec:
    return DesignSpec.from_config(
        load_config(PAPER_YAML, [f"design.slip_estimate_error={delta}", *more])
    )


@pytest.fixture(scope="module")
def robust_result():
    return synthesize(_spec(DELTA))


# ------------------------------------------------------------------ delta = 0 is today's design


def test_zero_error_gives_todays_mu_and_gains_bit_for_bit(paper_result):
    """delta = 0 is the paper's problem: on this machine the same solve bit for bit (solves
    are deterministic on one machine; another CPU's minimiser differs), and the stored mu to
    the regression's 1e-6 (the optimum is unique on every CPU)."""
    stored = json.loads((ROOT / "tests" / "regression" / "paper.json").read_text())
    result = synthesize(_spec(0.0))
    assert result.robust is None
    assert result.mu == paper_result.mu
    assert np.array_equal(result.gains, paper_result.gains)
    assert np.array_equal(result.P, paper_result.P)
    assert result.mu == pytest.approx(stored["design"]["mu"], rel=1e-6)


def test_zero_error_leaves_the_config_hash_of_stored_artefacts_alone():
    _, stored_sha, _ = stored_identity(V1)  # written before the key existed
    assert config_sha256(load_config(PAPER_YAML)) == stored_sha
    assert config_sha256(load_config(PAPER_YAML, ["design.slip_estimate_error=0"])) == stored_sha
    assert config_sha256(load_config(PAPER_YAML, ["design.slip_estimate_error=0.01"])) != (
        stored_sha
    )


def test_an_old_artefact_reads_without_robust_attributes():
    gains = CertifiedGains.read(V1)
    assert gains.robust is None
    assert "slip_estimate_error" not in gains.certificate.to_attrs()


def test_the_exact_slip_certificate_has_no_robust_rows(paper_spec, paper_result):
    cert = certify(paper_spec, paper_result.P, paper_result.mu, paper_result.gains)
    assert len(cert.checks()) == 7
    assert not any(k.startswith("robust") for k in cert.to_attrs())


# ------------------------------------------------------------------ refusals


@pytest.mark.parametrize(
    ("delta", "needle"),
    [(-0.01, ">= 0"), (float("nan"), ">= 0"), (float("inf"), ">= 0"), (0.2, "width")],
)
def test_meaningless_error_bounds_are_refused_naming_the_key(paper_spec, delta, needle):
    import dataclasses

    spec = dataclasses.replace(paper_spec, slip_estimate_error=delta)
    with pytest.raises(DesignRefused, match=r"design\.slip_estimate_error") as info:
        spec.check()
    assert needle in str(info.value)
    assert "\n" not in str(info.value)


# ------------------------------------------------------------------ the certificate can fail


def test_the_nominal_design_fails_the_robust_rows_beyond_its_tolerance(paper_result):
    """The paper's design keeps E(P) invariant only up to ~1.2 % (design/robust.py)."""
    spec = _spec(0.05)
    cert = certify(spec, paper_result.P, paper_result.mu, paper_result.gains)
    assert not cert.passed
    assert any("not certified invariant" in f for f in cert.failures)
    failed = [row.label for row in cert.checks() if row.passed is False]
    assert any(label.startswith("E(P) invariant") for label in failed)
    assert cert.robust_dense_gain > 1  # the dense samples see it too


# ------------------------------------------------------------------ the paper config at 1 %


@pytest.mark.slow
def test_the_paper_config_certifies_robustly_at_one_percent(robust_result, paper_result):
    r = robust_result
    cert = r.certificate
    assert cert.passed, cert.failures
    assert r.spec.sample_time == 0.1
    rows = {row.label: row for row in cert.checks()}
    dense = [row for label, row in rows.items() if f"{DENSE_SAMPLES} pts" in label]
    assert len(dense) == 2
    assert all(row.passed for row in dense)
    assert cert.robust_dense_gain <= 1
    assert cert.robust_worst_gain <= 1 + rb.INVARIANCE_RTOL
    assert r.robust.slip_estimate_error == DELTA
    assert 0 < r.robust.kappa < 1
    assert r.robust.cover_boxes == r.robust.cover_splits**2
    assert r.mu >= paper_result.mu  # the robust problem's feasible set is a subset


@pytest.mark.slow
def test_the_robust_design_tolerates_at_least_its_error_bound(robust_result):
    r = robust_result
    tolerated, _ = rb.slip_error_bounds(r.spec, r.P, r.gains)
    assert tolerated >= DELTA


@pytest.mark.slow
def test_the_robust_artefact_round_trips_and_is_rechecked_on_load(robust_result, tmp_path):
    cfg = load_config(PAPER_YAML, [f"design.slip_estimate_error={DELTA}"])
    gains = CertifiedGains.from_synthesis(
        robust_result,
        config_sha256=config_sha256(cfg),
        config_name=cfg.name,
        config_yaml=dump_yaml(cfg),
    )
    path = gains.save(tmp_path / "r.h5")
    back = CertifiedGains.read(path, expected_sha256=config_sha256(cfg))
    assert back.robust == robust_result.robust
    assert back.spec.slip_estimate_error == DELTA
    attrs = back.certificate.to_attrs()
    assert attrs["slip_estimate_error"] == DELTA
    assert attrs["robust_dense_samples"] == DENSE_SAMPLES
    with h5py.File(path, "r+") as f:  # the rate is provenance the hashes cover
        f.attrs["robust_kappa"] = 0.5
    with pytest.raises(ArtifactError, match="meta_sha256"):
        CertifiedGains.read(path)


@pytest.mark.slow
def test_mu_does_not_decrease_with_the_error_bound(robust_result, paper_result):
    """The true sets are nested in delta, so are the covers: mu(delta) is non-decreasing (up to
    the rate search, whose grid is the same for every delta)."""
    mus = [paper_result.mu, synthesize(_spec(0.005)).mu, robust_result.mu]
    mus.append(synthesize(_spec(0.015)).mu)
    assert all(math.isfinite(m) for m in mus)
    assert all(b >= a * (1 - 1e-6) for a, b in itertools.pairwise(mus)), mus


@pytest.mark.slow
def test_an_error_bound_too_large_gets_the_largest_that_certifies_as_advice():
    """Issue 20: at 2.5 % the paper config has no robust design at 0.1 s; the advice bisects
    the bound and suggests one that certified through synth's own solve."""
    from slipbench.studies.advice import DELTA_STEPS, advise

    cfg = load_config(PAPER_YAML, ["design.slip_estimate_error=0.025"])
    suggestions = advise(cfg)
    assert suggestions
    first = suggestions[0]
    assert len(first.sets) == 1
    key, _, value = first.sets[0].partition("=")
    assert key == "design.slip_estimate_error"
    assert 0.025 / 2**DELTA_STEPS <= float(value) < 0.025
    assert math.isfinite(first.mu)
    assert synthesize(_spec(float(value))).certificate.passed  # checked again, independently
