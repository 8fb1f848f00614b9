"""Refusal of meaningless designs before any solve."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slipbench.config import load_config
from slipbench.design import model
from slipbench.design.scheduling import blend, multilinear_weights
from slipbench.design.spec import DesignSpec, eta_bar, slip_range_reasons
from slipbench.errors import DesignRefused

from ..conftest import PAPER_YAML


def test_eta_bar_of_the_paper():
    assert eta_bar(2.5, 1.5, 0.3) == pytest.approx(2.5 - 1.5 / 0.7, rel=1e-15)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        (["design.slip=[0.1, 0.5]"], "eta_bar"),
        (["design.slip=[0.3, 0.1]"], "design.slip: lo 0.3 > hi 0.1"),
        (["design.slip=[0.1, 1.0]"], "design.slip: hi must be < 1"),
        (["design.slip=[-2e6, 0.2]"], "design.slip: 2e+06 is beyond the sane range"),
        (["design.wheel_speed_ref=[1.5, 0.4]"], "lo 1.5 > hi 0.4"),
        (["design.wheel_speed_ref=[0.0, 0.4]"], "wheel_speed_ref: lo must be > 0"),
        (["sample_time=0"], "sample_time must be > 0"),
        (["robot.wheel_base=-0.5"], "robot.wheel_base must be > 0"),
        (["robot.max_wheel_speed=0"], "robot.max_wheel_speed must be > 0"),
        (["design.Q=[[1,0,0],[0,-1,0],[0,0,1]]"], "design.Q must be positive semidefinite"),
        (["design.Q=[[1,1,0],[0,1,0],[0,0,1]]"], "design.Q must be symmetric"),
        (["design.R=[1, 0]"], "design.R must be positive definite"),
        (["design.performance_box=[1.2, 0.3, 0.17]"], "not inside the state box"),
        (["design.error_max=[1, 0, 0.5]"], "design.error_max must be > 0"),
    ],
)
def test_refusals_name_the_numbers(override, needle):
    cfg = load_config(PAPER_YAML, override)
    with pytest.raises(DesignRefused, match=None) as info:
        DesignSpec.from_config(cfg)
    assert needle in str(info.value)
    assert "\n" not in str(info.value)


def test_eta_bar_refusal_names_the_values():
    cfg = load_config(PAPER_YAML, ["design.slip=[0.1, 0.5]"])
    with pytest.raises(DesignRefused) as info:
        DesignSpec.from_config(cfg)
    assert "2.5 - 1.5/(1 - 0.5) = -0.5 <= 0" in str(info.value)


def test_Q_psd_singular_is_accepted():
    """A positive semi-definite Q with a zero weight is a valid design (the certificate then
    rests its strictness on the spectral radius); it reaches the spec as given."""
    spec = DesignSpec.from_config(load_config(PAPER_YAML, ["design.Q=[1, 1, 0]"]))
    assert_allclose(spec.Q, np.diag([1.0, 1.0, 0.0]), rtol=0, atol=0)
    assert_allclose(np.linalg.eigvalsh(spec.Q), [0.0, 1.0, 1.0], rtol=0, atol=0)


BRAKING = ["design.slip=[-0.1, 0.2]"]


def test_only_an_upper_bound_below_one_and_an_ordered_range_are_asked_of_the_slip():
    """The derivation of slip_range_reasons: 1 - i > 0 on Gamma is all the math needs."""
    for lo, hi in ((-0.1, 0.2), (0.0, 0.25), (-0.5, -0.1), (0.2, 0.2), (-3.0, 0.9)):
        assert slip_range_reasons(lo, hi) == [], (lo, hi)
    assert slip_range_reasons(0.3, 0.1) == ["design.slip: lo 0.3 > hi 0.1"]
    (why,) = slip_range_reasons(-0.1, 1.0)
    assert why.startswith("design.slip: hi must be < 1 (slip 1 means no traction;")
    assert why.endswith("divide by 1 - i), found 1")


def test_a_braking_range_builds_its_vertices_and_margins():
    spec = DesignSpec.from_config(load_config(PAPER_YAML, BRAKING))
    assert_allclose(spec.slip_bounds, [-0.1, 0.2], rtol=0, atol=0)
    v = spec.vertices
    assert v.shape == (16, 4)
    # the product order of gamma_vertices: bit 3 - m of j set when coordinate m is at hi
    for j in range(16):
        want = [
            (0.4, 1.5)[(j >> 3) & 1],
            (0.4, 1.5)[(j >> 2) & 1],
            (-0.1, 0.2)[(j >> 1) & 1],
            (-0.1, 0.2)[j & 1],
        ]
        assert_allclose(v[j], want, rtol=0, atol=0)
    assert_allclose(spec.gamma_lo, [0.4, 0.4, -0.1, -0.1], rtol=0, atol=0)
    assert_allclose(spec.gamma_hi, [1.5, 1.5, 0.2, 0.2], rtol=0, atol=0)
    # A_gamma (14) with alpha_r = (v_r (1 - i_r) - v_l (1 - i_l)) / b: 1 - i = 1.1 on braking
    A = spec.A(v)
    alpha = (v[:, 0] * (1 - v[:, 2]) - v[:, 1] * (1 - v[:, 3])) / 0.5
    assert_allclose(A[:, 0, 1], 0.1 * alpha, rtol=1e-15)
    assert_allclose(A[:, 1, 2], 0.1 * 0.5 * (v[:, 0] + v[:, 1]), rtol=1e-15)
    C, d = spec.input_map(v)
    assert_allclose(d, v[:, :2] / (1 - v[:, 2:]), rtol=1e-15)
    assert_allclose(C[:, 0, 0], -1 / (1 - v[:, 2]), rtol=1e-15)
    assert spec.eta_bar == pytest.approx(2.5 - 1.5 / 0.8, rel=1e-15)
    # the lower margin's smallest nominal wheel speed is below v_ref^lo on a braking wheel
    assert spec.eta_lower == pytest.approx(0.4 / 1.1, rel=1e-15)
    assert spec.refusals() == []


def test_the_steps_of_the_derivation_hold_inside_a_braking_gamma():
    """Steps 1 and 4 of slip_range_reasons, numerically: the multilinear weights reproduce
    A_gamma and the homogenised input bound at interior points with i < 0, and d = v_ref /
    (1 - i) is extreme at the corners eta_bar and eta_lower are built from."""
    spec = DesignSpec.from_config(load_config(PAPER_YAML, BRAKING))
    gamma = np.random.default_rng(5).uniform(spec.gamma_lo, spec.gamma_hi, (500, 4))
    assert (gamma[:, 2:] < 0).any()
    lam = multilinear_weights(gamma, spec.gamma_lo, spec.gamma_hi)
    assert_allclose(blend(lam, spec.A(spec.vertices)), spec.A(gamma), rtol=0, atol=1e-14)
    # v^M (1 - i_w) - v_w^ref, the right side of the homogenised bound, is reproduced too
    homog = 2.5 * (1 - spec.vertices[:, 2:]) - spec.vertices[:, :2]
    assert_allclose(blend(lam, homog), 2.5 * (1 - gamma[:, 2:]) - gamma[:, :2], atol=1e-14)
    _, d = spec.input_map(gamma)
    _, d_vertices = spec.input_map(spec.vertices)
    assert d.max() <= d_vertices.max() == pytest.approx(1.5 / 0.8, rel=1e-15)
    assert d.min() >= d_vertices.min() == pytest.approx(0.4 / 1.1, rel=1e-15)


def test_controllability_needs_no_sign_of_the_slip():
    """Step 2: rank [B, A B, A^2 B] = 3 at every vertex of a braking range."""
    v = model.gamma_vertices([0.4, 1.5], [-0.5, -0.1])
    A, B = model.lpv_A(v, 0.5, 0.1), model.lpv_B(0.1)
    for Aj in A:
        ctrb = np.hstack([B, Aj @ B, Aj @ Aj @ B])
        assert np.linalg.matrix_rank(ctrb) == 3
