"""Kinematics of a differential-drive robot under longitudinal slip, and its LPV error model.

Every function is pure and batched: arrays carry any number of leading batch axes and the
physical quantity in the last axis.  Units: metres, seconds, radians; slip is dimensionless.

Equation numbers refer to the paper ("Adaptive Control for a Mobile Robot Under Slip Conditions
Using an LMI-Based Approach").
"""

from __future__ import annotations

import itertools
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "GAMMA_COLUMNS",
    "LPV_G",
    "ModelKind",
    "alpha",
    "body_velocity",
    "error_rates",
    "gamma_vertices",
    "input_map",
    "lpv_A",
    "lpv_B",
    "lpv_F",
    "tracking_error",
    "unicycle_rates",
    "virtual_inputs",
    "wheel_speeds",
    "wheels_from_v_omega",
    "zoh_step",
]

ModelKind = Literal["paper", "jacobian"]

#: Column order of the scheduling parameter gamma (Remark 2).
GAMMA_COLUMNS = ("v_r_ref", "v_l_ref", "i_r", "i_l")


def body_velocity(wheels: ArrayLike, slip: ArrayLike, wheel_base: float) -> NDArray:
    """Linear and angular velocity of the robot body, eq. (3).

    Parameters
    ----------
    wheels : (..., 2) array
        Linear wheel speeds ``[v_r, v_l]`` [m/s].
    slip : (..., 2) array
        Longitudinal slips ``[i_r, i_l]`` [-].
    wheel_base : float
        b [m].

    Returns
    -------
    (..., 2) array
        ``[v, omega]`` [m/s, rad/s].
    """
    eff = np.asarray(wheels, dtype=float) * (1.0 - np.asarray(slip, dtype=float))
    v = 0.5 * (eff[..., 0] + eff[..., 1])
    omega = (eff[..., 0] - eff[..., 1]) / wheel_base
    return np.stack([v, omega], axis=-1)


def unicycle_rates(pose: ArrayLike, wheels: ArrayLike, slip: ArrayLike, wheel_base: float):
    """Time derivative of the pose ``[x, y, theta]`` under slip, eq. (3); shape (..., 3)."""
    pose = np.asarray(pose, dtype=float)
    vw = body_velocity(wheels, slip, wheel_base)
    v, omega = vw[..., 0], vw[..., 1]
    return np.stack([v * np.cos(pose[..., 2]), v * np.sin(pose[..., 2]), omega], axis=-1)


def zoh_step(
    pose: ArrayLike, wheels: ArrayLike, slip: ArrayLike, wheel_base: float, dt: float
) -> NDArray:
    """Integrate eq. (3) exactly over ``dt`` with wheel speeds and slip held constant.

    With constant ``v`` and ``omega`` the robot moves on a circular arc; the chord is
    ``v dt sinc(omega dt / 2)`` along the mean heading ``theta + omega dt / 2``, which is exact
    and well defined as ``omega -> 0``.

    Parameters
    ----------
    pose : (..., 3) array
        ``[x, y, theta]`` [m, m, rad] at the start of the sample.
    wheels, slip : (..., 2) arrays
        Applied wheel speeds [m/s] and true slip [-], held over the sample.
    wheel_base, dt : float
        b [m] and the sample length [s].

    Returns
    -------
    (..., 3) array
        The pose at the end of the sample.
    """
    pose = np.asarray(pose, dtype=float)
    vw = body_velocity(wheels, slip, wheel_base)
    half = 0.5 * vw[..., 1] * dt
    chord = vw[..., 0] * dt * np.sinc(half / np.pi)  # np.sinc(x) = sin(pi x) / (pi x)
    heading = pose[..., 2] + half
    return np.stack(
        [
            pose[..., 0] + chord * np.cos(heading),
            pose[..., 1] + chord * np.sin(heading),
            pose[..., 2] + 2.0 * half,
        ],
        axis=-1,
    )


def tracking_error(pose_ref: ArrayLike, pose: ArrayLike) -> NDArray:
    """Tracking error in the robot frame, eq. (6); shape (..., 3) ``[e_x, e_y, e_theta]``.

    ``e_theta`` is wrapped to ``[-pi, pi]`` so that a full turn is no error.
    """
    pose_ref = np.asarray(pose_ref, dtype=float)
    pose = np.asarray(pose, dtype=float)
    dx = pose_ref[..., 0] - pose[..., 0]
    dy = pose_ref[..., 1] - pose[..., 1]
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    dth = pose_ref[..., 2] - pose[..., 2]
    dth = dth - (2.0 * np.pi) * np.round(dth / (2.0 * np.pi))
    return np.stack([c * dx + s * dy, -s * dx + c * dy, dth], axis=-1)


def error_rates(
    e: ArrayLike, wheels: ArrayLike, ref: ArrayLike, slip: ArrayLike, wheel_base: float
) -> NDArray:
    """Exact (nonlinear) tracking-error dynamics, eq. (7); shape (..., 3).

    Parameters
    ----------
    e : (..., 3) array
        ``[e_x, e_y, e_theta]`` of (6).
    wheels, ref, slip : (..., 2) arrays
        Applied wheel speeds, reference wheel speeds [m/s] and true slips [-].
    """
    e = np.asarray(e, dtype=float)
    vw = body_velocity(wheels, slip, wheel_base)
    vw_ref = body_velocity(ref, np.zeros(2), wheel_base)
    v, omega = vw[..., 0], vw[..., 1]
    v_ref, omega_ref = vw_ref[..., 0], vw_ref[..., 1]
    return np.stack(
        [
            omega * e[..., 1] + v_ref * np.cos(e[..., 2]) - v,
            -omega * e[..., 0] + v_ref * np.sin(e[..., 2]),
            omega_ref - omega,
        ],
        axis=-1,
    )


def virtual_inputs(
    wheels: ArrayLike, ref: ArrayLike, slip: ArrayLike, wheel_base: float
) -> NDArray:
    """Virtual control inputs ``[u_1, u_2]`` of eqs. (8)-(9); shape (..., 2).

    ``u_1 = v_ref - v`` and ``u_2 = omega_ref - omega`` with ``v, omega`` the body velocity
    the wheel speeds ``wheels`` [m/s] produce under ``slip``; ``ref`` is ``[v_r^ref, v_l^ref]``.
    """
    return body_velocity(ref, np.zeros(2), wheel_base) - body_velocity(wheels, slip, wheel_base)


def wheel_speeds(u: ArrayLike, ref: ArrayLike, slip: ArrayLike, wheel_base: float) -> NDArray:
    """Wheel speeds that realise the virtual inputs ``u`` under ``slip``, eqs. (15)-(16).

    The exact inverse of :func:`virtual_inputs` for slips below one; shape (..., 2) [m/s].
    """
    u = np.asarray(u, dtype=float)
    ref = np.asarray(ref, dtype=float)
    slip = np.asarray(slip, dtype=float)
    half_b_u2 = 0.5 * wheel_base * u[..., 1]
    v_r = (ref[..., 0] - u[..., 0] - half_b_u2) / (1.0 - slip[..., 0])
    v_l = (-ref[..., 1] + u[..., 0] - half_b_u2) / (-1.0 + slip[..., 1])
    return np.stack([v_r, v_l], axis=-1)


def wheels_from_v_omega(v: ArrayLike, omega: ArrayLike, wheel_base: float) -> NDArray:
    """Slip-free inverse kinematics: ``v_r = v + b omega / 2``, ``v_l = v - b omega / 2``.

    ``v`` [m/s] and ``omega`` [rad/s] are (...,) arrays; the result is (..., 2) [m/s].
    """
    v = np.asarray(v, dtype=float)
    half = 0.5 * wheel_base * np.asarray(omega, dtype=float)
    return np.stack([v + half, v - half], axis=-1)


def input_map(gamma: ArrayLike, wheel_base: float) -> tuple[NDArray, NDArray]:
    """Affine map from ``u`` to the wheel speeds, eq. (27): ``v = C_gamma u + d_gamma``.

    Parameters
    ----------
    gamma : (..., 4) array
        ``[v_r^ref, v_l^ref, i_r, i_l]``.

    Returns
    -------
    C : (..., 2, 2) array
        Row 0 is the right wheel's ``C_gamma`` of (27), row 1 the left wheel's [(m/s) per unit u].
    d : (..., 2) array
        ``[v_r^ref / (1 - i_r), v_l^ref / (1 - i_l)]`` [m/s].
    """
    gamma = np.asarray(gamma, dtype=float)
    inv_r = 1.0 / (1.0 - gamma[..., 2])
    inv_l = 1.0 / (1.0 - gamma[..., 3])
    half_b = 0.5 * wheel_base
    C = np.stack(
        [
            np.stack([-inv_r, -half_b * inv_r], axis=-1),
            np.stack([-inv_l, half_b * inv_l], axis=-1),
        ],
        axis=-2,
    )
    d = np.stack([gamma[..., 0] * inv_r, gamma[..., 1] * inv_l], axis=-1)
    return C, d


def alpha(gamma: ArrayLike, wheel_base: float, model: ModelKind = "paper") -> NDArray:
    """The rotation coefficient of the linear error model; shape (...,) [rad/s].

    ``model="paper"``: the paper's ``alpha_r = (v_r^ref (1 - i_r) - v_l^ref (1 - i_l)) / b``
    below (10).  ``model="jacobian"``: the Jacobian of (7) at ``e = 0, u = 0`` under the virtual
    inputs, ``omega_ref = (v_r^ref - v_l^ref) / b``.  They differ by
    ``(v_r^ref i_r - v_l^ref i_l) / b`` and agree only when ``v_r^ref i_r = v_l^ref i_l`` (for
    instance without slip).
    """
    gamma = np.asarray(gamma, dtype=float)
    if model == "paper":
        return (gamma[..., 0] * (1.0 - gamma[..., 2]) - gamma[..., 1] * (1.0 - gamma[..., 3])) / (
            wheel_base
        )
    if model == "jacobian":
        return (gamma[..., 0] - gamma[..., 1]) / wheel_base
    msg = f"model must be 'paper' or 'jacobian', found {model!r}"
    raise ValueError(msg)


def lpv_F(gamma: ArrayLike, wheel_base: float, model: ModelKind = "paper") -> NDArray:
    """Rate matrix ``F_gamma = (A_gamma - I) / T_m`` of (12)/(14); shape (..., 3, 3) [1/s].

    ``A_gamma = I + T_m F_gamma`` and ``B_d = T_m G``: the delta-operator form of the model, in
    which nothing cancels as ``T_m`` shrinks.
    """
    gamma = np.asarray(gamma, dtype=float)
    a = alpha(gamma, wheel_base, model)
    c = 0.5 * (gamma[..., 0] + gamma[..., 1])
    zero = np.zeros_like(a)
    return np.stack(
        [
            np.stack([zero, a, zero], axis=-1),
            np.stack([-a, zero, c], axis=-1),
            np.stack([zero, zero, zero], axis=-1),
        ],
        axis=-2,
    )


#: ``G = B_d / T_m`` of (14): u_1 drives e_x, u_2 drives e_theta.
LPV_G = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])


def lpv_A(
    gamma: ArrayLike, wheel_base: float, sample_time: float, model: ModelKind = "paper"
) -> NDArray:
    """Discrete LPV state matrix ``A_gamma`` of eq. (14) (forward Euler of (12)); (..., 3, 3)."""
    gamma = np.asarray(gamma, dtype=float)
    a = sample_time * alpha(gamma, wheel_base, model)
    c = sample_time * 0.5 * (gamma[..., 0] + gamma[..., 1])
    one = np.ones_like(a)
    zero = np.zeros_like(a)
    return np.stack(
        [
            np.stack([one, a, zero], axis=-1),
            np.stack([-a, one, c], axis=-1),
            np.stack([zero, zero, one], axis=-1),
        ],
        axis=-2,
    )


def lpv_B(sample_time: float) -> NDArray:
    """Discrete input matrix ``B_d`` of eq. (14); shape (3, 2)."""
    return sample_time * LPV_G


def gamma_vertices(v_ref_bounds: ArrayLike, slip_bounds: ArrayLike) -> NDArray:
    """The 16 vertices of the box Gamma, shape (16, 4), columns :data:`GAMMA_COLUMNS`.

    Order: ``itertools.product`` over v_r^ref, v_l^ref, i_r, i_l, each ``lo`` then ``hi``; vertex
    ``j`` has bit ``3 - m`` of ``j`` set when coordinate ``m`` is at its upper bound.
    """
    v = tuple(float(x) for x in v_ref_bounds)
    s = tuple(float(x) for x in slip_bounds)
    return np.array(list(itertools.product(v, v, s, s)), dtype=float)
