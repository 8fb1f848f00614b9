"""The paper's adaptive law (42)-(44): u = K(gamma) e, wheels by (15)(16)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.controllers.base import Command, LawContext
from slipbench.closedloop.controllers.registry import register
from slipbench.closedloop.engine.laws import KernelLaw
from slipbench.design.law import scheduled_command
from slipbench.design.model import ModelKind, alpha, lpv_A
from slipbench.design.scheduling import (
    LPTable,
    exact_lp_weights_at,
    lp_weights,
    multilinear_weights,
)

__all__ = ["Adaptive", "AdaptiveLP", "AdaptiveParams"]
from slipbench.errors import UsageError
from slipbench.fields import StrictModel


class AdaptiveParams(StrictModel):
    """The paper's adaptive law (42)-(44) takes no parameters beyond the artefact."""


@dataclass(frozen=True, eq=False)
class Adaptive:
    """``K(gamma) = sum_j lambda_j(gamma) K_j`` with the unique multilinear weights of
    ``gamma = (v_r^ref, v_l^ref, i_r_est, i_l_est)`` in the box Gamma.

    The same computation as the deployed :class:`slipbench.design.law.Law`, without its
    saturation (the simulator saturates and counts).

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

    def kernel_law(self) -> KernelLaw | None:
        """The compiled kernel's description of this law (None for a subclass, which may
        change it)."""
        if type(self) is not Adaptive:
            return None
        return KernelLaw.of("adaptive", flat=self._flat, lo=self.vertices[0], hi=self.vertices[-1])

    def __call__(self, e: NDArray, ref: NDArray, slip_est: NDArray) -> Command:
        gamma = self.gamma(ref, slip_est)
        e = np.asarray(e, dtype=float)
        wheels, u = scheduled_command(
            self.weights(gamma), self._flat, e, gamma[:, :2], gamma[:, 2:], self.wheel_base
        )
        return Command(wheels, u)


@dataclass(frozen=True, eq=False)
class AdaptiveLP(Adaptive):
    """The same law with lambda a vertex solution of the paper's LP (42).

    The LP's solution is not unique; :func:`~slipbench.design.scheduling.exact_lp_weights`
    constructs one basic feasible solution exactly, batched, continuous in gamma (the barycentric
    coordinates in a fixed triangulation of the LP points).  ``solver="highs"`` solves one LP per
    run and step with HiGHS instead (some vertex of the solution set; the paper's on-line cost).
    """

    sample_time: float = 0.1
    model: ModelKind = "paper"
    name: str = "adaptive_lp"
    solver: str = "exact"
    _A_vertices: NDArray = field(init=False, repr=False)
    _table: LPTable = field(init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        A = lpv_A(self.vertices, self.wheel_base, self.sample_time, self.model)
        object.__setattr__(self, "_A_vertices", A)
        object.__setattr__(self, "_table", LPTable(A))

    def kernel_law(self) -> KernelLaw | None:
        """The compiled kernel's description of this law: the gains and the LP's
        triangulation; None for the HiGHS variant or a degenerate LP table (a segment)."""
        table = self._table
        if self.solver != "exact" or table.simplices.shape[1] != 3:
            return None
        model = 0.0 if self.model == "paper" else 1.0
        return KernelLaw.of(
            "adaptive_lp",
            scalars=(0.0, 0.0, self.sample_time, model),
            flat=self._flat,
            lo=self.vertices[0],
            hi=self.vertices[-1],
            origin=table.origin,
            inverse=table.inverse,
            simplices=table.simplices,
        )

    def weights(self, gamma: NDArray) -> NDArray:
        if self.solver == "highs":
            A = lpv_A(gamma, self.wheel_base, self.sample_time, self.model)
            return lp_weights(A, self._A_vertices)
        T = self.sample_time  # the two entries of A_gamma that (42) matches, without A itself
        points = np.stack(
            [T * alpha(gamma, self.wheel_base, self.model), T * 0.5 * (gamma[:, 0] + gamma[:, 1])],
            axis=-1,
        )
        return exact_lp_weights_at(points, self._table)


@register(
    "adaptive",
    params=AdaptiveParams,
    rank=40,
    color="#1f77b4",
    needs_gains=True,
    reads_slip=True,
    summary="The paper's law (42)-(44), multilinear scheduling weights (certified inside Gamma).",
)
def _adaptive(params: AdaptiveParams, ctx: LawContext) -> Adaptive:
    return Adaptive(ctx.gains, ctx.vertices, ctx.wheel_base)


@register(
    "adaptive_lp",
    params=AdaptiveParams,
    rank=50,
    color="#9467bd",
    linestyle="--",
    needs_gains=True,
    reads_slip=True,
    summary="The same gains with lambda a vertex solution of the paper's LP (42), constructed "
    "exactly (not certified inside Gamma: the certificate checks the multilinear weights).",
)
def _adaptive_lp(params: AdaptiveParams, ctx: LawContext) -> AdaptiveLP:
    return AdaptiveLP(
        ctx.gains, ctx.vertices, ctx.wheel_base, sample_time=ctx.sample_time, model=ctx.model
    )


@register(
    "lmi_fixed",
    params=AdaptiveParams,
    rank=45,
    color="#17becf",
    linestyle="-.",
    needs_gains=True,
    reads_slip=True,
    summary="Problem (40) with one gain for every vertex (unscheduled, certified by the same "
    "certificate), wheels by (15)(16): what scheduling buys.",
)
def _lmi_fixed(params: AdaptiveParams, ctx: LawContext) -> Adaptive:
    if ctx.fixed_gain is None:
        msg = (
            f"controller lmi_fixed: the artefact has no certified unscheduled design "
            f"({ctx.fixed_status}); leave lmi_fixed out of controllers"
        )
        raise UsageError(msg)
    gains = np.broadcast_to(np.asarray(ctx.fixed_gain, dtype=float), (len(ctx.vertices), 2, 3))
    return Adaptive(gains.copy(), ctx.vertices, ctx.wheel_base, name="lmi_fixed")
