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
  paper's proof of the input bound (50) assumes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["blend", "lp_weights", "multilinear_weights"]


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


def _lp_rows(A: NDArray) -> NDArray:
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
    A_eq = np.vstack([_lp_rows(A_vertices).T, np.ones((1, n_vert))])
    targets = _lp_rows(A_gamma).reshape(-1, 2)
    out = np.full((targets.shape[0], n_vert), np.nan)
    c = np.zeros(n_vert)
    for i, rhs in enumerate(targets):
        res = linprog(c, A_eq=A_eq, b_eq=np.append(rhs, 1.0), bounds=(0.0, None), method="highs")
        if res.status == 0:
            out[i] = res.x
    return out.reshape((*A_gamma.shape[:-2], n_vert))
