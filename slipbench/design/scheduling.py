"""Scheduling weights lambda(gamma) that blend the 16 vertex gains into K(gamma).

Two ways are offered:

* :func:`multilinear_weights` -- the tensor-product (multilinear) weights of gamma in the box
  Gamma.  They are unique, non-negative, sum to one, continuous in gamma, reproduce gamma
  (``sum_j lambda_j gamma^j = gamma``), and therefore reproduce *every* function that is affine in
  each coordinate of gamma separately -- in particular ``A_gamma`` of (14), whose entries are
  bilinear in (v^ref, i).  This is what slipbench's adaptive law uses.
* :func:`lp_weights` -- the paper's linear program (42): any lambda >= 0 with sum one and
  ``sum_j lambda_j A^j = A_gamma``.  The LP has 16 unknowns and 3 independent equations
  (the entries ``T alpha`` and ``T (v_r^ref + v_l^ref) / 2`` of A and the sum), so its solution is
  not unique: the solver returns *a* vertex of the solution polytope, which can jump as gamma moves
  and need not reproduce gamma -- and then ``C_gamma K(gamma)`` is not the convex combination the
  paper's proof of the input bound (50) assumes.  HiGHS solves it, one LP per point (1.4 ms).
* :func:`exact_lp_weights` -- a basic feasible solution of the same LP constructed exactly, batched
  (no solver): (42) asks for a convex combination of the 16 points ``p_j = (T alpha_j, T c_j)``
  that equals ``p(gamma)``.  :class:`LPTable` triangulates the convex hull of the ``p_j`` once (a
  fan from its lexicographically smallest vertex, counter-clockwise); the weights are the
  barycentric coordinates of ``p(gamma)`` in the first triangle that contains it, so at most 3 are
  non-zero, their columns ``(p_j, 1)`` are independent (a vertex of the feasible polytope), and
  they are continuous in gamma (neighbouring triangles agree on their shared edge).  This is what
  the ``adaptive_lp`` controller uses; HiGHS stays as the test oracle.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "LPTable",
    "blend",
    "exact_lp_weights",
    "exact_lp_weights_at",
    "lp_points",
    "lp_weights",
    "multilinear_weights",
]


def multilinear_weights(gamma: ArrayLike, lo: ArrayLike, hi: ArrayLike) -> NDArray:
    """Tensor-product weights of ``gamma`` over the 2^m vertices of the box ``[lo, hi]``.

    Parameters
    ----------
    gamma : (..., m) array
        Points; coordinates outside ``[lo, hi]`` are clipped to the box (the caller is expected
        to keep them inside and to count what it clips).
    lo, hi : (m,) arrays
        Box corners.  A degenerate axis (``lo == hi``) puts all weight on its ``lo`` vertices.

    Returns
    -------
    (..., 2**m) array
        Weights in the vertex order of :func:`~.model.gamma_vertices` (bit ``m-1-k`` of
        the vertex index set when coordinate ``k`` is at ``hi``).
    """
    gamma = np.asarray(gamma, dtype=float)
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    width = hi - lo
    safe = np.where(width > 0, width, 1.0)
    t = np.where(width > 0, np.clip((gamma - lo) / safe, 0.0, 1.0), 0.0)
    # Work on the transposed (vertex, point) layout: every product has the long axis innermost.
    tt = t.reshape(-1, t.shape[-1]).T  # (m, M)
    w = np.stack([1.0 - tt[0], tt[0]])
    for k in range(1, tt.shape[0]):
        # append coordinate k as the next, less significant bit of the vertex index
        w = (w[:, None, :] * np.stack([1.0 - tt[k], tt[k]])[None, :, :]).reshape(-1, tt.shape[1])
    return w.T.reshape(*t.shape[:-1], w.shape[0])


def blend(weights: ArrayLike, vertex_values: ArrayLike) -> NDArray:
    """``sum_j weights[..., j] * vertex_values[j]``: e.g. K(gamma) from the vertex gains (43).

    ``weights`` is (..., N), ``vertex_values`` is (N, ...); the result is (..., *value_shape).
    """
    weights = np.asarray(weights, dtype=float)
    values = np.asarray(vertex_values, dtype=float)
    return np.tensordot(weights, values, axes=([-1], [0]))


def lp_points(A: NDArray) -> NDArray:
    """The independent entries of A_gamma in (14): (1, 2) -> T alpha, (2, 3) -> T v_ref."""
    return np.stack([A[..., 0, 1], A[..., 1, 2]], axis=-1)


def lp_weights(A_gamma: ArrayLike, A_vertices: ArrayLike) -> NDArray:
    """Solve the paper's feasibility LP (42) for each A_gamma with HiGHS.

    Parameters
    ----------
    A_gamma : (..., 3, 3) array
        Current LPV matrices.
    A_vertices : (N, 3, 3) array
        The vertex matrices A^j.

    Returns
    -------
    (..., N) array
        A feasible lambda per matrix (HiGHS' answer to a zero objective: some vertex of the
        solution set).  Rows where the LP is infeasible (A_gamma outside the polytope) are NaN.

    Notes
    -----
    Only the two non-constant entries of (14) and the sum constraint are imposed; the constant
    entries (1 and 0) follow from the sum.  One LP per matrix: this is the paper's on-line cost.
    """
    from scipy.optimize import linprog  # imported here: 0.5 s that the other paths never need

    A_gamma = np.asarray(A_gamma, dtype=float)
    A_vertices = np.asarray(A_vertices, dtype=float)
    n_vert = A_vertices.shape[0]
    A_eq = np.vstack([lp_points(A_vertices).T, np.ones((1, n_vert))])
    targets = lp_points(A_gamma).reshape(-1, 2)
    out = np.full((targets.shape[0], n_vert), np.nan)
    c = np.zeros(n_vert)
    for i, rhs in enumerate(targets):
        res = linprog(c, A_eq=A_eq, b_eq=np.append(rhs, 1.0), bounds=(0.0, None), method="highs")
        if res.status == 0:
            out[i] = res.x
    return out.reshape((*A_gamma.shape[:-2], n_vert))


def _hull(points: NDArray, tol: float) -> list[int]:
    """Indices of the convex hull of 2-D ``points``, counter-clockwise from the
    lexicographically smallest point (Andrew's monotone chain; collinear points dropped)."""
    order = sorted(range(len(points)), key=lambda i: (points[i, 0], points[i, 1], i))
    uniq: list[int] = []
    for i in order:
        if not uniq or np.abs(points[i] - points[uniq[-1]]).max() > tol:
            uniq.append(i)

    def cross(o: int, a: int, b: int) -> float:
        (ox, oy), (ax, ay), (bx, by) = points[o], points[a], points[b]
        return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)

    lower: list[int] = []
    for i in uniq:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= tol:
            lower.pop()
        lower.append(i)
    upper: list[int] = []
    for i in reversed(uniq):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= tol:
            upper.pop()
        upper.append(i)
    return lower[:-1] + upper[:-1]


class LPTable:
    """The triangulated convex hull of the LP points ``p_j`` of (42), built once per design.

    Parameters
    ----------
    A_vertices : (N, 3, 3) array
        The vertex matrices ``A^j``.
    """

    def __init__(self, A_vertices: ArrayLike) -> None:
        pts = lp_points(np.asarray(A_vertices, dtype=float))
        self.n_vertices = pts.shape[0]
        scale = max(float(np.abs(pts).max()), 1e-300)
        self.points = pts
        hull = _hull(pts, 1e-12 * scale * scale)
        if len(hull) >= 3:
            self.simplices = np.array(
                [[hull[0], hull[i], hull[i + 1]] for i in range(1, len(hull) - 1)]
            )
            a, b, c = (pts[self.simplices[:, k]] for k in range(3))
            self.origin = a
            self.inverse = np.linalg.inv(np.stack([b - a, c - a], axis=-1))  # (T, 2, 2)
        elif len(hull) == 2:  # all points on a segment
            self.simplices = np.array([[hull[0], hull[1]]])
        else:  # one point
            self.simplices = np.array([[hull[0]]])
        self.tol = 1e-12


def exact_lp_weights(A_gamma: ArrayLike, table: LPTable) -> NDArray:
    """A basic feasible solution of (42) for each A_gamma, constructed exactly (see the module
    docstring); shape (..., N).  Rows outside the convex hull of the ``p_j`` are NaN."""
    A_gamma = np.asarray(A_gamma, dtype=float)
    return exact_lp_weights_at(lp_points(A_gamma), table)


def exact_lp_weights_at(points: ArrayLike, table: LPTable) -> NDArray:
    """:func:`exact_lp_weights` for the LP points ``p(gamma) = (T alpha, T c)`` (..., 2)."""
    points = np.asarray(points, dtype=float)
    lead = points.shape[:-1]
    target = points.reshape(-1, 2)
    m = target.shape[0]
    out = np.full((m, table.n_vertices), np.nan)
    if table.simplices.shape[1] == 3:  # all triangles at once; the first one that contains it
        inv, o = table.inverse, table.origin
        rx = target[:, 0:1] - o[None, :, 0]  # (m, T)
        ry = target[:, 1:2] - o[None, :, 1]
        l1 = inv[None, :, 0, 0] * rx + inv[None, :, 0, 1] * ry
        l2 = inv[None, :, 1, 0] * rx + inv[None, :, 1, 1] * ry
        l0 = 1.0 - l1 - l2
        tol = -table.tol
        inside = (l0 >= tol) & (l1 >= tol) & (l2 >= tol)
        first = np.argmax(inside, axis=1)
        rows = np.flatnonzero(inside[np.arange(m), first])
        k = first[rows]
        w = np.clip(np.stack([l0[rows, k], l1[rows, k], l2[rows, k]], axis=1), 0.0, None)
        w /= w.sum(axis=1, keepdims=True)
        out[rows] = 0.0
        out[rows[:, None], table.simplices[k]] = w
        return out.reshape((*lead, table.n_vertices))
    todo = np.ones(m, dtype=bool)
    P = table.points
    for simplex in table.simplices:
        if not todo.any():
            break
        if len(simplex) == 2:
            a, b = P[simplex]
            d = b - a
            t = ((target[todo] - a) @ d) / (d @ d)
            bary = np.stack([1.0 - t, t], axis=1)
        else:
            bary = np.ones((int(todo.sum()), 1))
        inside = (bary >= -table.tol).all(axis=1)
        recon = bary @ P[simplex]  # off the segment (or the point) is outside
        span = max(float(np.abs(P).max()), 1e-300)
        inside &= np.abs(recon - target[todo]).max(axis=1) <= 1e-12 * span
        rows = np.flatnonzero(todo)[inside]
        w = np.clip(bary[inside], 0.0, None)
        w /= w.sum(axis=1, keepdims=True)
        out[rows] = 0.0
        out[rows[:, None], simplex[None, :]] = w
        todo[rows] = False
    return out.reshape((*lead, table.n_vertices))
