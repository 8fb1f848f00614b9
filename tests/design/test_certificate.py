"""The certificate accepts the solved design and rejects any tampering with it."""

from __future__ import annotations

import numpy as np
import pytest

from slipbench.design.certificate import LYAPUNOV_RTOL, certify


def test_solved_design_passes(paper_result):
    r = paper_result
    c = certify(r.spec, r.P, r.mu, r.gains)
    assert c.passed, c.failures
    assert c.lyapunov_vertex_max_eig <= LYAPUNOV_RTOL
    assert c.lyapunov_interior_max_eig <= LYAPUNOV_RTOL
    assert c.spectral_radius_max < 1
    assert c.input_margin_min >= 0
    assert c.performance_max_level <= 1 + 1e-6
    assert c.interior_samples >= 1000


def test_certificate_is_deterministic(paper_result):
    r = paper_result
    a = certify(r.spec, r.P, r.mu, r.gains)
    b = certify(r.spec, r.P, r.mu, r.gains)
    assert a == b


def _active_vertices(r):
    from slipbench.design.certificate import lyapunov_residual

    L, reference, _ = lyapunov_residual(r.spec, r.P, r.mu, r.spec.vertices, r.gains)
    lam = np.linalg.eigvalsh(L)[:, -1] / reference
    return np.flatnonzero(lam > -1e-6)


def test_the_lyapunov_lmi_is_tight_at_the_extreme_rotation_vertices(paper_result):
    # vertices 6 = (0.4, 1.5, 0.3, 0.1) and 9 = (1.5, 0.4, 0.1, 0.3): largest |alpha_r|
    assert list(_active_vertices(paper_result)) == [6, 9]


@pytest.mark.parametrize("scale", [1.05, 0.95])
@pytest.mark.parametrize("entry", [(0, 0), (1, 1), (1, 2)])
def test_perturbed_gain_at_an_active_vertex_is_rejected(paper_result, scale, entry):
    r = paper_result
    for vertex in _active_vertices(r):
        gains = r.gains.copy()
        gains[(vertex, *entry)] *= scale  # 5 % on one entry of one vertex gain
        c = certify(r.spec, r.P, r.mu, gains)
        assert not c.passed
        assert any("Lyapunov" in f for f in c.failures)


def test_smaller_mu_is_rejected(paper_result):
    r = paper_result
    c = certify(r.spec, r.P, 0.99 * r.mu, r.gains)
    assert not c.passed
    assert c.lyapunov_vertex_max_eig > LYAPUNOV_RTOL


def test_shrunk_ellipsoid_loses_the_performance_region(paper_result):
    r = paper_result
    c = certify(r.spec, 1.01 * r.P, r.mu, r.gains)
    assert not c.passed
    assert any("performance region" in f for f in c.failures)


def test_large_gains_violate_the_input_bound(paper_result):
    r = paper_result
    c = certify(r.spec, r.P, r.mu * 100, r.gains * 3)
    assert c.input_margin_min < 0
    assert any("input bound" in f for f in c.failures)


def test_non_finite_input_fails_cleanly(paper_result):
    r = paper_result
    gains = r.gains.copy()
    gains[0, 0, 0] = np.nan
    c = certify(r.spec, r.P, r.mu, gains)
    assert not c.passed


def test_indefinite_P_fails_cleanly(paper_result):
    r = paper_result
    c = certify(r.spec, -r.P, r.mu, r.gains)
    assert not c.passed
    assert "positive definite" in c.failures[0]


def _at_margin(r, target, input_bounds="upper"):
    """The paper design checked against a v^M (and, with ``both``, a lowest wheel speed) moved
    so that its input margin (and lower input margin) is ``target`` m/s."""
    from dataclasses import replace

    c0 = certify(r.spec, r.P, r.mu, r.gains)
    spec = replace(r.spec, max_wheel_speed=r.spec.max_wheel_speed - c0.input_margin_min + target)
    if input_bounds == "both":
        low = spec.min_wheel_speed + c0.input_lower_margin_min - target
        spec = replace(spec, input_bounds="both", min_wheel_speed=low)
    return certify(spec, r.P, r.mu, r.gains)


@pytest.mark.parametrize("input_bounds", ["upper", "both"])
def test_the_printed_verdicts_are_the_certificates_own(paper_result, input_bounds):
    """A margin between -MARGIN_RTOL v^M and -MARGIN_RTOL passes the certificate (v^M = 2.5
    m/s), and the CLI prints it as ok: it once printed FAIL for a certificate that passed."""
    from slipbench.cli.common import certificate_lines
    from slipbench.design.certificate import MARGIN_RTOL

    c = _at_margin(paper_result, -1.5e-6, input_bounds)
    assert -MARGIN_RTOL * c.max_wheel_speed < c.input_margin_min < -MARGIN_RTOL
    if input_bounds == "both":
        assert -MARGIN_RTOL * c.max_wheel_speed < c.input_lower_margin_min < -MARGIN_RTOL
    assert c.passed, c.failures
    rows = c.checks()
    lines = certificate_lines(c)
    assert len(lines) == len(rows) == 7
    for row, line in zip(rows, lines, strict=True):
        assert f"{row.label:<28} {row.value:<14} {row.rule:<24}" in line
        assert line.endswith({None: "info", True: "ok", False: "FAIL"}[row.passed]), line
    assert all(row.passed is not False for row in rows)
    imposed = "lower input margin [m/s]" if input_bounds == "both" else "lowest wheel speed [m/s]"
    assert rows[-1].label == imposed


@pytest.mark.parametrize("input_bounds", ["upper", "both"])
def test_failures_are_the_failed_rows_and_printed_as_fail(paper_result, input_bounds):
    """Just outside the tolerance: passed, failures and the printed FAIL from the same rows."""
    from slipbench.cli.common import certificate_lines

    c = _at_margin(paper_result, -3e-6, input_bounds)
    assert not c.passed
    failed = [r for r in c.checks() if r.passed is False]
    labels = ["input margin [m/s]", "lower input margin [m/s]"]
    assert [r.label for r in failed] == labels[: 1 + (input_bounds == "both")]
    assert c.failures == tuple(r.failure for r in failed)
    assert "input bound violated on the ellipsoid" in c.failures[0]
    printed = [line for line in certificate_lines(c) if line.endswith("FAIL")]
    assert len(printed) == len(failed)
