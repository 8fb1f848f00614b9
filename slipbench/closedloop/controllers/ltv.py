"""WPILib's LTV unicycle controller (the successor of Ramsete), and the same with [13]'s slip
compensation.

The error dynamics of a unicycle linearised at the reference speed v,
``A = [[0, 0, 0], [0, 0, v], [0, 0, 0]]``, ``B = [[1, 0], [0, 0], [0, 1]]`` for the error
``e = (e_x, e_y, e_theta)`` of (6) and the body-velocity corrections ``(dv, domega)``, are
discretised by zero-order hold at T_m; ``K(v) = (B'SB + R)^-1 B'SA`` with S the stabilising
solution of the discrete algebraic Riccati equation, Bryson's rule for the costs:
``Q = diag(1 / q_i^2)``, ``R = diag(1 / r_i^2)``.  The command is ``v = v_ref + (K e)_0``,
``omega = omega_ref + (K e)_1``; the wheel speeds follow from ``(v, omega)`` (no slip knowledge),
or are divided by ``(1 - i_est)`` for ``ltv_slip_compensated``.  As in WPILib, ``|v| < 1e-4`` is
replaced by ``1e-4`` (the pair is not stabilisable at v = 0).

K is tabulated once over the speeds the design range allows (``[min, max]`` of the reference
wheel speeds, :data:`TABLE_POINTS` Chebyshev-spaced speeds) and interpolated with a cubic spline
per entry; the table is checked against direct DARE solves at the midpoints between its nodes
when it is built, and refused (falls back to a DARE per distinct speed) if the relative error
exceeds :data:`TABLE_RTOL`.  Speeds outside the table are solved directly.  A table is a
function of (T_m, the tolerances, the speed range) only, so it is built once per process for
each of them (:func:`ltv_table`) and shared by both laws and by every chunk of a compare.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from slipbench.closedloop.controllers.base import Command, ControllerContext
from slipbench.closedloop.controllers.registry import register
from slipbench.closedloop.engine.laws import E0, E1, E2, KernelLaw, body_command, kernel_law
from slipbench.design.model import virtual_inputs, wheels_from_v_omega
from slipbench.fields import Positive, StrictModel

__all__ = [
    "LTVParams",
    "LTVUnicycle",
    "Spline",
    "ltv_gain",
    "ltv_kernel",
    "ltv_table",
    "not_a_knot",
]

#: Speeds below this magnitude are replaced by it [m/s] (WPILib).
MIN_SPEED = 1e-4
TABLE_POINTS = 65
TABLE_RTOL = 1e-6


class LTVParams(StrictModel):
    """Bryson tolerances of WPILib's LTVUnicycleController."""

    q_tolerance: tuple[Positive, Positive, Positive] = Field(
        (0.0625, 0.125, 2.0),
        description="Acceptable errors [m, m, rad] of (e_x, e_y, e_theta): Q = diag(1/q^2).",
    )
    r_effort: tuple[Positive, Positive] = Field(
        (1.0, 2.0),
        description="Acceptable corrections [m/s, rad/s] of (v, omega): R = diag(1/r^2).",
    )


def _discrete(v: float, T: float) -> tuple[NDArray, NDArray]:
    """Zero-order hold of (A(v), B) over T: exact, since A is nilpotent (A^2 = 0)."""
    A = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, v], [0.0, 0.0, 0.0]])
    B = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    Ad = np.eye(3) + A * T
    Bd = (np.eye(3) * T + A * (T * T / 2.0)) @ B
    return Ad, Bd


def ltv_gain(v: float, T: float, q_tolerance, r_effort) -> NDArray:
    """The LQR gain K (2, 3) at the speed ``v`` [m/s] and sample time ``T`` [s]."""
    from scipy.linalg import solve_discrete_are

    v = float(v)
    if abs(v) < MIN_SPEED:
        v = MIN_SPEED if v >= 0 else -MIN_SPEED
    Ad, Bd = _discrete(v, T)
    Q = np.diag(1.0 / np.asarray(q_tolerance, dtype=float) ** 2)
    R = np.diag(1.0 / np.asarray(r_effort, dtype=float) ** 2)
    S = solve_discrete_are(Ad, Bd, Q, R)
    return np.linalg.solve(Bd.T @ S @ Bd + R, Bd.T @ S @ Ad)


@lru_cache(maxsize=32)
def ltv_table(T: float, q_tolerance: tuple, r_effort: tuple, lo: float, hi: float):
    """``(lo, hi, spline)``: the cubic spline of K(v) (6 entries) over ``[lo, hi]`` [m/s] at
    :data:`TABLE_POINTS` Chebyshev-spaced speeds, or None when ``hi <= lo`` or the spline
    misses a direct solve at a midpoint by more than :data:`TABLE_RTOL` (relative).

    Cached per process (arguments hashable: floats and tuples of floats): the two LTV laws of a
    compare, and every chunk of a long one, share one table instead of 129 DARE solves each.
    The spline is shared, not copied: nothing may modify it.
    """
    if not hi > lo:
        return None
    k = np.arange(TABLE_POINTS)
    nodes = 0.5 * (lo + hi) - 0.5 * (hi - lo) * np.cos(np.pi * k / (TABLE_POINTS - 1))
    direct = [ltv_gain(v, T, q_tolerance, r_effort) for v in nodes]
    gains = np.stack(direct).reshape(TABLE_POINTS, 6)
    spline = Spline(nodes, not_a_knot(nodes, gains))
    mid = 0.5 * (nodes[1:] + nodes[:-1])
    exact = np.stack([ltv_gain(v, T, q_tolerance, r_effort) for v in mid]).reshape(mid.size, 6)
    scale = np.abs(exact).max(axis=1, keepdims=True)
    if np.max(np.abs(spline.values(mid) - exact) / scale) > TABLE_RTOL:
        return None
    return (lo, hi, spline)


def not_a_knot(x: NDArray, y: NDArray) -> NDArray:
    """Coefficients (4, n - 1, m) of the not-a-knot cubic spline through ``(x, y)``, ``x``
    (n >= 4,) increasing, ``y`` (n, m): ``scipy.interpolate.CubicSpline(x, y).c``, by the same
    arithmetic (the tridiagonal system for the slopes solved by ``solve_banded``, then the
    Hermite coefficients), bit for bit (tested), without importing scipy.interpolate, which
    brings scipy.optimize, sparse, special and spatial (~0.35 s of a compare's start-up).
    """
    from scipy.linalg import solve_banded

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    n, dx = x.size, np.diff(x)
    dxr = dx.reshape(dx.size, 1)
    slope = np.diff(y, axis=0) / dxr
    A = np.zeros((3, n))  # banded: upper, main and lower diagonals
    b = np.empty_like(y)
    A[1, 1:-1] = 2 * (dx[:-1] + dx[1:])
    A[0, 2:] = dx[:-1]
    A[-1, :-2] = dx[1:]
    b[1:-1] = 3 * (dxr[1:] * slope[:-1] + dxr[:-1] * slope[1:])
    A[1, 0] = dx[1]
    A[0, 1] = x[2] - x[0]
    d = x[2] - x[0]
    b[0] = ((dxr[0] + 2 * d) * dxr[1] * slope[0] + dxr[0] ** 2 * slope[1]) / d
    A[1, -1] = dx[-2]
    A[-1, -2] = x[-1] - x[-3]
    d = x[-1] - x[-3]
    b[-1] = (dxr[-1] ** 2 * slope[-2] + (2 * d + dxr[-1]) * dxr[-2] * slope[-1]) / d
    s = solve_banded((1, 1), A, b, overwrite_ab=True, overwrite_b=True, check_finite=False)
    t = (s[:-1] + s[1:] - 2 * slope) / dxr
    return np.stack((t / dxr, (slope - s[:-1]) / dxr - t, s[:-1], y[:-1]))


@dataclass(frozen=True, eq=False)
class Spline:
    """A piecewise cubic: breakpoints ``x`` (n,), coefficients ``c`` (4, n - 1, m), highest
    power first, local to each interval's left end (scipy's ``PPoly`` layout)."""

    x: NDArray
    c: NDArray

    def values(self, v: NDArray) -> NDArray:
        """The spline at ``v`` (k,) inside ``[x[0], x[-1]]``, (k, m) (numpy, for the table's
        check; :meth:`__call__` is scipy's evaluation, what the numpy loop runs)."""
        i = np.clip(np.searchsorted(self.x, v, side="right") - 1, 0, self.x.size - 2)
        s = (np.asarray(v) - self.x[i])[:, None]
        c = self.c[:, i]
        return ((c[0] * s + c[1]) * s + c[2]) * s + c[3]

    def __call__(self, v: NDArray) -> NDArray:
        """The spline at ``v`` (k,), (k, m), by ``scipy.interpolate.PPoly``."""
        from scipy.interpolate import PPoly

        return PPoly.construct_fast(self.c, self.x)(v)


@dataclass(frozen=True, eq=False)
class LTVUnicycle:
    """The LTV unicycle law, batched.

    Parameters
    ----------
    wheel_base, sample_time : float
        b [m], T_m [s].
    q_tolerance : (3,) floats
        [m, m, rad].
    r_effort : (2,) floats
        [m/s, rad/s].
    speed_range : (2,) floats
        Reference speeds to tabulate K over [m/s].
    compensate_slip : bool
        Divide the wheel speeds by (1 - i_est) ([13]).
    """

    wheel_base: float
    sample_time: float
    q_tolerance: tuple = (0.0625, 0.125, 2.0)
    r_effort: tuple = (1.0, 2.0)
    speed_range: tuple = (0.4, 1.5)
    compensate_slip: bool = False
    _table: object = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_table", self._build_table())

    @property
    def name(self) -> str:
        return "ltv_slip_compensated" if self.compensate_slip else "ltv_unicycle"

    def _direct(self, v: float) -> NDArray:
        return ltv_gain(v, self.sample_time, self.q_tolerance, self.r_effort)

    def _build_table(self):
        lo, hi = (float(x) for x in self.speed_range)
        q = tuple(float(x) for x in self.q_tolerance)
        r = tuple(float(x) for x in self.r_effort)
        return ltv_table(float(self.sample_time), q, r, lo, hi)

    def gains(self, v: NDArray) -> NDArray:
        """K at each reference speed, (n, 2, 3)."""
        v = np.asarray(v, dtype=float).reshape(-1)
        out = np.empty((v.size, 6))
        inside = np.zeros(v.size, dtype=bool)
        if self._table is not None:
            lo, hi, spline = self._table
            inside = (v >= lo) & (v <= hi)
            if inside.any():
                out[inside] = spline(v[inside])
        for s in np.unique(v[~inside]):
            out[~inside & (v == s)] = self._direct(s).reshape(6)
        return out.reshape(-1, 2, 3)

    def kernel_law(self) -> KernelLaw | None:
        """The compiled kernel's description of this law (:func:`ltv_kernel`): the spline of
        K(v); None when the gains are solved per speed (no table), which the numpy loop
        runs."""
        if self._table is None:
            return None
        spline = self._table[2]
        compensate = 1.0 if self.compensate_slip else 0.0
        return KernelLaw.of(
            "ltv", scalars=(compensate, 0.0, 0.0, 0.0), knots=spline.x, coef=spline.c
        )

    def body_command(self, e: NDArray, ref: NDArray) -> tuple[NDArray, NDArray]:
        """``(v, omega)`` of the law, each (n,) [m/s, rad/s]."""
        e = np.atleast_2d(np.asarray(e, dtype=float))
        ref = np.broadcast_to(np.asarray(ref, dtype=float), (e.shape[0], 2))
        v_ref = 0.5 * (ref[:, 0] + ref[:, 1])
        w_ref = (ref[:, 0] - ref[:, 1]) / self.wheel_base
        K = self.gains(v_ref)
        du = np.einsum("nij,nj->ni", K, e)
        return v_ref + du[:, 0], w_ref + du[:, 1]

    def __call__(self, e: NDArray, ref: NDArray, slip_est: NDArray) -> Command:
        v, omega = self.body_command(e, ref)
        wheels = wheels_from_v_omega(v, omega, self.wheel_base)
        if self.compensate_slip:
            wheels = wheels / (1.0 - np.asarray(slip_est, dtype=float))
        return Command(wheels, virtual_inputs(wheels, ref, slip_est, self.wheel_base))


@kernel_law("ltv")
def ltv_kernel(law, V, m, b, r0, r1):
    """The kernel law of :class:`LTVUnicycle` (see :mod:`slipbench.closedloop.engine.laws`):
    K(v_ref) from the cubic spline (``law.knots``, ``law.coef``) as scipy's ``PPoly``
    evaluates it, one K for the step, then rows O0..O3 of the block's ``m`` runs;
    ``law.scalars[0]``: 1 divides the wheels by (1 - i_est), 0 does not."""
    v_ref = 0.5 * (r0 + r1)
    w_ref = (r0 - r1) / b
    knots = law.knots
    coef = law.coef
    lo = 0
    hi = knots.shape[0] - 1
    while hi - lo > 1:  # the last knot <= v_ref (clamped to the first and last interval)
        mid = (lo + hi) // 2
        if knots[mid] <= v_ref:
            lo = mid
        else:
            hi = mid
    dx = v_ref - knots[lo]
    gain = np.empty(6)
    for c in range(6):
        acc = 0.0
        for p in range(4):
            acc = acc * dx + coef[p, lo, c]
        gain[c] = acc
    g0, g1, g2, g3, g4, g5 = gain[0], gain[1], gain[2], gain[3], gain[4], gain[5]
    comp = law.scalars[0] != 0.0
    for j in range(m):
        e0, e1, e2 = V[E0, j], V[E1, j], V[E2, j]
        v = v_ref + (g0 * e0 + g1 * e1 + g2 * e2)
        omega = w_ref + (g3 * e0 + g4 * e1 + g5 * e2)
        body_command(V, j, v, omega, comp, b, r0, r1)


def _speed_range(ctx: ControllerContext) -> tuple[float, float]:
    v = np.asarray(ctx.vertices, dtype=float)[:, :2]  # wheel speed corners of Gamma
    return float(v.min()), float(v.max())  # v_ref = (v_r + v_l) / 2 lies in this range


def _make(params: LTVParams, ctx: ControllerContext, compensate: bool) -> LTVUnicycle:
    return LTVUnicycle(
        ctx.wheel_base,
        ctx.sample_time,
        tuple(params.q_tolerance),
        tuple(params.r_effort),
        _speed_range(ctx),
        compensate,
    )


@register(
    "ltv_unicycle",
    params=LTVParams,
    rank=32,
    summary="WPILib's LTV unicycle controller: discrete LQR at the reference speed, no slip.",
)
def _ltv(params: LTVParams, ctx: ControllerContext) -> LTVUnicycle:
    return _make(params, ctx, False)


@register(
    "ltv_slip_compensated",
    params=LTVParams,
    rank=34,
    reads_slip=True,
    summary="The LTV unicycle controller with each wheel divided by (1 - slip estimate) [13].",
)
def _ltv_slip(params: LTVParams, ctx: ControllerContext) -> LTVUnicycle:
    return _make(params, ctx, True)
