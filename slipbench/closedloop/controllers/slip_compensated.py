"""The slip-compensated law of [13]: the linear [8] law with each wheel divided by (1 - i_est)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.controllers.base import ControllerContext
from slipbench.closedloop.controllers.canudas import BaselineParams, Canudas
from slipbench.closedloop.controllers.registry import register
from slipbench.closedloop.engine.laws import KernelLaw

__all__ = ["SlipCompensated"]


@dataclass(frozen=True)
class SlipCompensated(Canudas):
    """``v_w = v_w^[8] / (1 - i_w_est)``: the wheels spin faster to make up for the slip."""

    @property
    def name(self) -> str:
        return "slip_compensated"

    def wheel_map(self, wheels: NDArray, slip_est: NDArray) -> NDArray:
        return wheels / (1.0 - np.asarray(slip_est))

    def kernel_law(self) -> KernelLaw | None:
        """The compiled kernel's form of this law: [8]'s kernel law with the division
        (:func:`~slipbench.closedloop.controllers.canudas.canudas_kernel`); None for a
        subclass."""
        if type(self) is not SlipCompensated:
            return None
        return self.kernel_form(compensate=True)


@register(
    "slip_compensated",
    params=BaselineParams,
    rank=30,
    reads_slip=True,
    reference="[13]",
    summary="[8] with each wheel speed divided by (1 - slip estimate), after [13].",
)
def _slip_compensated(params: BaselineParams, ctx: ControllerContext) -> SlipCompensated:
    return SlipCompensated(ctx.wheel_base, params.zeta, params.beta)
