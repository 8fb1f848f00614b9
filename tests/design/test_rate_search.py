"""The S-procedure rate search of the robust problem (40): the scan by half decades of
``1 - kappa``, the golden-section steps that follow, and a search that starts from a given rate."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slipbench.config import load_config
from slipbench.design.formulation import Problem40
from slipbench.design.ladder import ladder
from slipbench.design.rate_search import GOLDEN_STEPS, RATE_START, RATE_STEP, search_rate
from slipbench.design.spec import DesignSpec

from ..conftest import PAPER_YAML


@pytest.fixture(scope="module")
def searched():
    """The paper config at slip_estimate_error 0.01 on the coarsest cover: one compiled problem,
    the scan alone, then the whole search."""
    spec = DesignSpec.from_config(load_config(PAPER_YAML, ["design.slip_estimate_error=0.01"]))
    first = ladder(spec, "clarabel")[0]
    problem = Problem40(cover_splits=1)
    scan = search_rate(problem, spec, first, refine=False)
    full = search_rate(problem, spec, first)
    return spec, first, problem, scan, full


@pytest.mark.slow
def test_the_scan_goes_down_by_half_decades_to_the_first_infeasible_rate(searched):
    spec, _, _, scan, _ = searched
    r = np.array([1.0 - kappa for kappa, _ in scan.solves])
    mus = np.array([mu for _, mu in scan.solves])
    assert r[0] == pytest.approx(spec.sample_time * RATE_START, rel=1e-12)
    assert_allclose(r[:-1] / r[1:], RATE_STEP, rtol=1e-12)
    assert not math.isfinite(mus[-1])
    assert np.isfinite(mus[:-1]).any()
    assert scan.mu == np.min(mus)
    assert scan.kappa == scan.solves[int(np.argmin(mus))][0]


@pytest.mark.slow
def test_the_golden_steps_follow_the_scan_and_only_lower_mu(searched):
    _, _, _, scan, full = searched
    assert full.solves[: len(scan.solves)] == scan.solves
    assert len(full.solves) == len(scan.solves) + GOLDEN_STEPS
    assert full.mu <= scan.mu
    assert full.mu == min(mu for _, mu in full.solves)
    assert 0.0 < full.kappa < 1.0
    assert full.outcome is not None
    assert full.outcome.mu == full.mu


@pytest.mark.slow
def test_a_search_around_a_rate_skips_the_scan(searched):
    spec, first, problem, _, full = searched
    again = search_rate(problem, spec, first, full.kappa)
    assert again.solves[0][0] == pytest.approx(full.kappa, rel=1e-12)  # the first solve
    assert again.solves[0][1] == pytest.approx(full.mu, rel=1e-9)
    assert len(again.solves) == GOLDEN_STEPS + 1
    assert again.mu <= full.mu
