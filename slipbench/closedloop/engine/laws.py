"""A controller as the compiled kernel sees it: a kind code and plain arrays (no numba here).

Each controller the kernel can run describes itself with a ``kernel_law()`` method returning a
:class:`KernelLaw` (or None when the kernel cannot run that instance); controllers without
the method run on the numpy loop.  :data:`KIND` is the one table of kind codes: the kernel
branches on its names, never on literal codes.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["KIND", "KernelLaw"]

#: Controller kinds the kernel knows, by the name of the law.
KIND = {
    "canudas": 0,
    "canudas_nonlinear": 1,
    "slip_compensated": 2,
    "adaptive": 3,
    "adaptive_lp": 4,
    "ltv_unicycle": 5,
    "ltv_slip_compensated": 6,
}


class KernelLaw(NamedTuple):
    """A controller as the kernel sees it (build it with :meth:`of`).

    Attributes
    ----------
    kind : int
        See :data:`KIND`.
    scalars : (4,) array
        (zeta, beta, T, model: 0 paper / 1 jacobian).
    flat : (16, 6) array
        Vertex gains, each (2, 3) flattened.
    lo, hi : (4,) arrays
        The box Gamma.
    origin, inverse, simplices : (n_t, 2), (n_t, 2, 2), (n_t, 3) int arrays
        The LP triangulation of ``adaptive_lp``.
    knots, coef : (M,), (4, M - 1, 6) arrays
        The cubic spline of the LTV gain K(v) (``ltv_*``).
    """

    kind: int
    scalars: NDArray
    flat: NDArray
    lo: NDArray
    hi: NDArray
    origin: NDArray
    inverse: NDArray
    simplices: NDArray
    knots: NDArray
    coef: NDArray

    @classmethod
    def of(
        cls,
        name: str,
        *,
        scalars=(0.0, 0.0, 0.0, 0.0),
        flat=None,
        lo=None,
        hi=None,
        origin=None,
        inverse=None,
        simplices=None,
        knots=None,
        coef=None,
    ) -> KernelLaw:
        """The law of kind ``KIND[name]``; what is not given is zeros.  Every array is a fresh
        C-ordered float (``simplices``: int64) copy, so every controller gives the kernel the
        same argument types (one compiled specialisation)."""

        def arr(x, default_shape, dtype=float):
            if x is None:
                return np.zeros(default_shape, dtype=dtype)
            return np.array(x, dtype=dtype, order="C")

        return cls(
            int(KIND[name]),
            arr(scalars, 4),
            arr(flat, (16, 6)),
            arr(lo, 4),
            arr(hi, 4),
            arr(origin, (1, 2)),
            arr(inverse, (1, 2, 2)),
            arr(simplices, (1, 3), np.int64),
            arr(knots, 2),
            arr(coef, (4, 1, 6)),
        )
