"""The LPV model: (3), (6), (7), (8)(9), (14), (15)(16), and the two linearisations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from slipbench.design import model

B = 0.5
T = 0.1


def test_lpv_A_is_equation_14_with_paper_alpha_r():
    gamma = np.array([1.2, 0.7, 0.25, 0.1])
    alpha_r = (1.2 - 1.2 * 0.25 - (0.7 - 0.7 * 0.1)) / B  # as written below (10)
    expected = np.array(
        [[1.0, T * alpha_r, 0.0], [-T * alpha_r, 1.0, T * (1.2 + 0.7) / 2], [0.0, 0.0, 1.0]]
    )
    assert_allclose(model.lpv_A(gamma, B, T, "paper"), expected, rtol=0, atol=1e-15)
    assert_allclose(model.lpv_B(T), [[T, 0], [0, 0], [0, T]], rtol=0, atol=0)


def test_lpv_A_is_batched():
    gammas = np.array([[1.2, 0.7, 0.25, 0.1], [0.4, 1.5, 0.3, 0.3]])
    batch = model.lpv_A(gammas, B, T)
    assert batch.shape == (2, 3, 3)
    for g, A in zip(gammas, batch, strict=True):
        assert_allclose(A, model.lpv_A(g, B, T), rtol=0, atol=0)


def test_vertices_order_is_product_lo_then_hi():
    v = model.gamma_vertices([0.4, 1.5], [0.1, 0.3])
    assert v.shape == (16, 4)
    assert_allclose(v[0], [0.4, 0.4, 0.1, 0.1])
    assert_allclose(v[1], [0.4, 0.4, 0.1, 0.3])  # last coordinate (i_l) varies fastest
    assert_allclose(v[8], [1.5, 0.4, 0.1, 0.1])
    assert_allclose(v[15], [1.5, 1.5, 0.3, 0.3])


finite = st.floats(-3, 3, allow_nan=False)
pos = st.floats(0.05, 3.0)
slips = st.floats(0.0, 0.95)


@settings(max_examples=200, deadline=None)
@given(u1=finite, u2=finite, vr=pos, vl=pos, ir=slips, il=slips)
def test_wheel_speeds_15_16_invert_virtual_inputs_8_9(u1, u2, vr, vl, ir, il):
    u = np.array([u1, u2])
    ref = np.array([vr, vl])
    slip = np.array([ir, il])
    wheels = model.wheel_speeds(u, ref, slip, B)
    assert_allclose(model.virtual_inputs(wheels, ref, slip, B), u, rtol=1e-9, atol=1e-9)


def test_virtual_inputs_match_equations_8_9_term_by_term():
    vr, vl, ir, il, rr, rl = 1.3, 0.9, 0.2, 0.15, 1.1, 0.8
    u1 = (-1 + ir) / 2 * vr + (-1 + il) / 2 * vl + rr / 2 + rl / 2
    u2 = (-1 + ir) / B * vr + (1 - il) / B * vl + rr / B - rl / B
    got = model.virtual_inputs([vr, vl], [rr, rl], [ir, il], B)
    assert_allclose(got, [u1, u2], rtol=1e-14)


def test_error_rates_7_match_differentiated_error_6():
    """(7) is the time derivative of (6) along the slip kinematics (3) of both robots."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        pose = rng.uniform([-1, -1, -np.pi], [1, 1, np.pi])
        pose_ref = pose + rng.uniform(-0.3, 0.3, 3)
        wheels, ref = rng.uniform(0.3, 1.5, 2), rng.uniform(0.3, 1.5, 2)
        slip = rng.uniform(0, 0.4, 2)
        h = 1e-6

        def err(t, pose=pose, pose_ref=pose_ref, wheels=wheels, ref=ref, slip=slip):
            p = pose + t * model.unicycle_rates(pose, wheels, slip, B)
            pr = pose_ref + t * model.unicycle_rates(pose_ref, ref, np.zeros(2), B)
            return model.tracking_error(pr, p)

        fd = (err(h) - err(-h)) / (2 * h)
        e = model.tracking_error(pose_ref, pose)
        assert_allclose(model.error_rates(e, wheels, ref, slip, B), fd, rtol=1e-6, atol=1e-7)


def _closed_form_rates(e, u, gamma):
    """(7) under the virtual inputs: wheels from (15)(16), then the exact error rates."""
    ref, slip = gamma[:2], gamma[2:]
    wheels = model.wheel_speeds(u, ref, slip, B)
    return model.error_rates(e, wheels, ref, slip, B)


@pytest.mark.parametrize(
    "gamma", [[1.2, 0.7, 0.25, 0.1], [0.4, 1.5, 0.3, 0.1], [1.0, 1.0, 0.0, 0.0]]
)
def test_jacobian_model_is_the_finite_difference_linearisation_of_7(gamma):
    gamma = np.asarray(gamma)
    h = 1e-6
    jac_e = np.column_stack(
        [
            (
                _closed_form_rates(h * d, np.zeros(2), gamma)
                - _closed_form_rates(-h * d, np.zeros(2), gamma)
            )
            / (2 * h)
            for d in np.eye(3)
        ]
    )
    jac_u = np.column_stack(
        [
            (
                _closed_form_rates(np.zeros(3), h * d, gamma)
                - _closed_form_rates(np.zeros(3), -h * d, gamma)
            )
            / (2 * h)
            for d in np.eye(2)
        ]
    )
    A_c_jac = model.lpv_A(gamma, B, 1.0, "jacobian") - np.eye(3)  # (14) with T = 1 minus I
    assert_allclose(jac_e, A_c_jac, rtol=1e-6, atol=1e-8)
    assert_allclose(jac_u, [[1, 0], [0, 0], [0, 1]], rtol=1e-6, atol=1e-8)
    A_c_paper = model.lpv_A(gamma, B, 1.0, "paper") - np.eye(3)
    if gamma[2] == 0 and gamma[3] == 0:
        assert_allclose(A_c_paper, jac_e, rtol=1e-6, atol=1e-8)
    else:  # the paper's alpha_r is not the Jacobian under slip
        assert np.abs(A_c_paper - jac_e).max() > 1e-3


@settings(max_examples=60, deadline=None)
@given(
    vr=st.floats(0.0, 2.5),
    vl=st.floats(0.0, 2.5),
    ir=st.floats(0, 0.6),
    il=st.floats(0, 0.6),
    th=st.floats(-np.pi, np.pi),
)
def test_zoh_step_matches_solve_ivp(vr, vl, ir, il, th):
    pose0 = np.array([0.3, -0.2, th])
    wheels, slip = np.array([vr, vl]), np.array([ir, il])
    sol = solve_ivp(
        lambda t, p: model.unicycle_rates(p, wheels, slip, B),
        (0.0, T),
        pose0,
        rtol=1e-12,
        atol=1e-13,
        method="DOP853",
    )
    assert_allclose(model.zoh_step(pose0, wheels, slip, B, T), sol.y[:, -1], rtol=1e-9, atol=1e-11)


def test_zoh_step_straight_line_limit():
    p = model.zoh_step([0.0, 0.0, 0.3], [1.0, 1.0], [0.2, 0.2], B, 2.0)
    assert_allclose(p, [1.6 * np.cos(0.3), 1.6 * np.sin(0.3), 0.3], rtol=1e-15, atol=1e-15)


def test_tracking_error_wraps_heading():
    e = model.tracking_error([0, 0, np.pi - 0.1], [0, 0, -np.pi + 0.1])
    assert_allclose(e[2], -0.2, atol=1e-12)
