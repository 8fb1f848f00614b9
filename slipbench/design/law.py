"""The on-line law (42)-(44) as deployed: one definition for the simulator, ``gains.law()`` and
the exported code.

For one sample, with inputs the error ``e`` (robot frame, (6)), the reference wheel speeds
``v_ref = (v_r^ref, v_l^ref)`` and the slip estimate ``slip_est = (i_r, i_l)``:

1. ``gamma = (v_ref, slip_est)`` is clamped into the box Gamma for the weights (flag 1 when a
   coordinate was outside);
2. ``lambda`` = the multilinear weights of the clamped gamma; ``K(gamma) = sum_j lambda_j K_j``
   (43); ``u = K e`` (44);
3. the wheel speeds realising ``u`` by (15)(16), with the raw ``v_ref`` and the slip estimate
   clamped into the design slip range;
4. saturated to ``[0, v^M]`` (flag 2 when a wheel was);
5. a non-finite input gives both wheel speeds 0 and flag 4 (alone).

Only step 2 inside Gamma and without saturation is what the certificate covers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slipbench.design.model import wheel_speeds
from slipbench.design.scheduling import multilinear_weights

__all__ = ["FLAG_CLAMPED", "FLAG_NONFINITE", "FLAG_SATURATED", "Law", "scheduled_command"]

FLAG_CLAMPED = 1
FLAG_SATURATED = 2
FLAG_NONFINITE = 4


def scheduled_command(
    weights: NDArray, flat_gains: NDArray, e: NDArray, v_ref: NDArray, slip: NDArray, b: float
) -> tuple[NDArray, NDArray]:
    """Wheel speeds and virtual inputs of ``u = K(gamma) e``, before any saturation.

    Parameters
    ----------
    weights : (n, 16) array
        Scheduling weights lambda(gamma).
    flat_gains : (16, 6) array
        Vertex gains ``K_j`` (2x3 each) as rows, row-major.
    e : (n, 3) array
        Tracking error [m, m, rad].
    v_ref, slip : (n, 2) arrays
        Reference wheel speeds [m/s] and the slip the wheel map (15)(16) divides by [-].
    b : float
        Wheel base [m].

    Returns
    -------
    wheels : (n, 2) array
        ``[v_r, v_l]`` [m/s].
    u : (n, 2) array
        ``[u_1, u_2]`` of (8)(9) [m/s, rad/s].
    """
    K = weights @ flat_gains  # (43): (n, 6), rows of K(gamma) side by side
    u = np.stack(
        [  # (44), column by column (faster than a batched matmul of 2x3 blocks)
            K[:, 0] * e[:, 0] + K[:, 1] * e[:, 1] + K[:, 2] * e[:, 2],
            K[:, 3] * e[:, 0] + K[:, 4] * e[:, 1] + K[:, 5] * e[:, 2],
        ],
        axis=-1,
    )
    return wheel_speeds(u, v_ref, slip, b), u


@dataclass(frozen=True, eq=False)
class Law:
    """The deployed law of a certified design, callable: ``law(e, v_ref, slip_est) -> wheels``.

    What ``CertifiedGains.law()`` and :func:`~slipbench.load_law` return, and what the exported
    C computes.  Not the numbers as the exporters write them
    (``slipbench.export.lawdata.LawData``), nor a simulator's controller
    (``slipbench.closedloop.controllers.base.Controller``, whose ``adaptive`` runs the same
    arithmetic, ``scheduled_command``), nor its kernel form
    (``slipbench.closedloop.engine.laws.KernelLaw``).

    Parameters
    ----------
    gains : (16, 2, 3) array
        Vertex gains ``K_j``.
    vertices : (16, 4) array
        Gamma vertices; the box is ``vertices[0]`` .. ``vertices[-1]``.
    wheel_base : float
        b [m].
    max_wheel_speed : float
        v^M [m/s].

    Examples
    --------
    >>> import numpy as np
    >>> from slipbench.design.model import gamma_vertices
    >>> law = Law(np.zeros((16, 2, 3)), gamma_vertices([0.4, 1.5], [0.1, 0.3]), 0.5, 2.5)
    >>> law([0.0, 0.0, 0.0], [1.0, 1.0], [0.2, 0.2])  # K e = 0: the wheels make up for the slip
    array([[1.25, 1.25]])
    >>> law.with_flags([0.0, 0.0, 0.0], [1.0, float("nan")], [0.2, 0.2])[1]
    array([4])
    """

    gains: NDArray
    vertices: NDArray
    wheel_base: float
    max_wheel_speed: float
    _flat: NDArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        flat = np.array(self.gains, dtype=float).reshape(-1, 6)
        flat.setflags(write=False)
        object.__setattr__(self, "_flat", flat)

    @property
    def gamma_lo(self) -> NDArray:
        """The lower corner ``vertices[0]`` of the box Gamma the law is scheduled on, (4,)."""
        return np.asarray(self.vertices[0], dtype=float)

    @property
    def gamma_hi(self) -> NDArray:
        """The upper corner ``vertices[-1]`` of the box Gamma the law is scheduled on, (4,)."""
        return np.asarray(self.vertices[-1], dtype=float)

    def gain(self, gamma: ArrayLike) -> NDArray:
        """``K(gamma)`` (43) with gamma clamped into Gamma; (n, 2, 3) for gamma (n, 4)."""
        g = np.atleast_2d(np.asarray(gamma, dtype=float))
        w = multilinear_weights(
            np.clip(g, self.gamma_lo, self.gamma_hi), self.gamma_lo, self.gamma_hi
        )
        return (w @ self._flat).reshape(-1, 2, 3)

    def with_flags(
        self, e: ArrayLike, v_ref: ArrayLike, slip_est: ArrayLike
    ) -> tuple[NDArray, NDArray]:
        """Wheel speeds (n, 2) [m/s] and flags (n,) (bitmask, see the module docstring).

        ``e`` is (n, 3) or (3,), ``v_ref`` and ``slip_est`` are (n, 2) or (2,).
        """
        e = np.atleast_2d(np.asarray(e, dtype=float))
        v_ref = np.atleast_2d(np.asarray(v_ref, dtype=float))
        slip = np.atleast_2d(np.asarray(slip_est, dtype=float))
        n = max(e.shape[0], v_ref.shape[0], slip.shape[0])
        e, v_ref, slip = (np.broadcast_to(x, (n, x.shape[1])) for x in (e, v_ref, slip))
        finite = np.isfinite(e).all(axis=1) & np.isfinite(v_ref).all(axis=1)
        finite &= np.isfinite(slip).all(axis=1)
        # non-finite rows are computed on zeros and overwritten below
        e, v_ref, slip = (np.where(finite[:, None], x, 0.0) for x in (e, v_ref, slip))
        lo, hi = self.gamma_lo, self.gamma_hi
        gamma = np.concatenate([v_ref, slip], axis=1)
        clamped = np.clip(gamma, lo, hi)
        weights = multilinear_weights(clamped, lo, hi)
        wheels, _ = scheduled_command(
            weights, self._flat, e, v_ref, clamped[:, 2:], self.wheel_base
        )
        applied = np.clip(wheels, 0.0, self.max_wheel_speed)
        flags = np.where((clamped != gamma).any(axis=1), FLAG_CLAMPED, 0)
        flags |= np.where((applied != wheels).any(axis=1), FLAG_SATURATED, 0)
        flags = np.where(finite, flags, FLAG_NONFINITE)
        applied[~finite] = 0.0
        return applied, flags.astype(np.int64)

    def __call__(self, e: ArrayLike, v_ref: ArrayLike, slip_est: ArrayLike) -> NDArray:
        """Wheel speeds ``[v_r, v_l]`` (n, 2) [m/s]; see :meth:`with_flags`."""
        return self.with_flags(e, v_ref, slip_est)[0]
