"""The paper's adaptive law (42)-(44): u = K(gamma) e, wheels by (15)(16)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.controllers.base import Command
from slipbench.design.model import ModelKind, lpv_A, wheel_speeds
from slipbench.design.scheduling import lp_weights, multilinear_weights


@dataclass(frozen=True, eq=False)
class Adaptive:
    """``K(gamma) = sum_j lambda_j(gamma) K_j`` with the unique multilinear weights of
    ``gamma = (v_r^ref, v_l^ref, i_r_est, i_l_est)`` in the box Gamma.

    Parameters
    ----------
    gains : (16, 2, 3) array
        Vertex gains from the artefact.
    vertices : (16, 4) array
        Gamma vertices (the box is ``vertices[0]`` .. ``vertices[-1]``).
    wheel_base : float
        b [m].
    """

    gains: NDArray
    vertices: NDArray
    wheel_base: float
    name: str = "adaptive"
    _flat: NDArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_flat", np.asarray(self.gains, dtype=float).reshape(-1, 6))

    def gamma(self, ref: NDArray, slip_est: NDArray) -> NDArray:
        """Stack the scheduling parameter, (n, 4)."""
        slip_est = np.asarray(slip_est, dtype=float)
        ref = np.broadcast_to(np.asarray(ref, dtype=float), slip_est.shape)
        return np.concatenate([ref, slip_est], axis=-1)

    def weights(self, gamma: NDArray) -> NDArray:
        """Scheduling weights lambda(gamma), (n, 16)."""
        return multilinear_weights(gamma, self.vertices[0], self.vertices[-1])

    def __call__(self, e: NDArray, ref: NDArray, slip_est: NDArray) -> Command:
        gamma = self.gamma(ref, slip_est)
        K = self.weights(gamma) @ self._flat  # (43): (n, 6), rows of K(gamma) side by side
        e = np.asarray(e, dtype=float)
        u = np.stack(
            [  # (44), column by column (faster than a batched matmul of 2x3 blocks)
                K[:, 0] * e[:, 0] + K[:, 1] * e[:, 1] + K[:, 2] * e[:, 2],
                K[:, 3] * e[:, 0] + K[:, 4] * e[:, 1] + K[:, 5] * e[:, 2],
            ],
            axis=-1,
        )
        return Command(wheel_speeds(u, gamma[:, :2], gamma[:, 2:], self.wheel_base), u)


@dataclass(frozen=True, eq=False)
class AdaptiveLP(Adaptive):
    """The same law with lambda from the paper's LP (42), one HiGHS solve per run and step.

    The LP's solution is not unique; HiGHS returns some vertex of the solution set.
    """

    sample_time: float = 0.1
    model: ModelKind = "paper"
    name: str = "adaptive_lp"
    _A_vertices: NDArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        A = lpv_A(self.vertices, self.wheel_base, self.sample_time, self.model)
        object.__setattr__(self, "_A_vertices", A)

    def weights(self, gamma: NDArray) -> NDArray:
        A = lpv_A(gamma, self.wheel_base, self.sample_time, self.model)
        return lp_weights(A, self._A_vertices)
