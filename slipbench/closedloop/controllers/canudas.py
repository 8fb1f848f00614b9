"""The Canudas de Wit et al. [8] linear tracking law, and its nonlinear (Ramsete) form."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from slipbench.closedloop.controllers.base import Command, LawContext
from slipbench.closedloop.controllers.registry import register
from slipbench.closedloop.engine.laws import KIND, KernelLaw
from slipbench.design.model import virtual_inputs, wheels_from_v_omega
from slipbench.fields import Positive, StrictModel

__all__ = ["BaselineParams", "Canudas"]


class BaselineParams(StrictModel):
    """Gains of the Canudas de Wit law [8]: k1 = k3 = 2 zeta sqrt(omega_ref^2 + beta v_ref^2)."""

    zeta: Positive = Field(0.6, description="Damping [-].")
    beta: Positive = Field(
        1.0, description="k2 = beta [1/m^2]: the turn-rate term is beta v_ref e_y [rad/s]."
    )


@dataclass(frozen=True)
class Canudas:
    """The law of [8]: ``v = v_ref cos e_theta + k1 e_x`` and
    ``omega = omega_ref + k2 v_ref s(e_theta) e_y + k3 e_theta``.

    ``k1 = k3 = 2 zeta sqrt(omega_ref^2 + beta v_ref^2)``, ``k2 = beta``; ``s = 1`` for the linear
    law [8] and ``s(e_theta) = sin(e_theta) / e_theta`` for the nonlinear (Ramsete) form.  Wheel
    speeds come from ``(v, omega)`` with no slip knowledge.

    Parameters
    ----------
    wheel_base : float
        b [m].
    zeta : float
        Damping [-].
    beta : float
        Gain [1/m^2] (``k2 v_ref e_y`` is a turn rate).
    nonlinear : bool
        Use the sinc(e_theta) term.
    """

    wheel_base: float
    zeta: float = 0.6
    beta: float = 1.0
    nonlinear: bool = False

    @property
    def name(self) -> str:
        return "canudas_nonlinear" if self.nonlinear else "canudas"

    def body_command(self, e: NDArray, ref: NDArray) -> tuple[NDArray, NDArray]:
        """``(v, omega)`` of the law, each (n,) [m/s, rad/s]."""
        e = np.asarray(e, dtype=float)
        ref = np.asarray(ref, dtype=float)
        v_ref = 0.5 * (ref[..., 0] + ref[..., 1])
        w_ref = (ref[..., 0] - ref[..., 1]) / self.wheel_base
        k13 = 2.0 * self.zeta * np.sqrt(w_ref**2 + self.beta * v_ref**2)
        ex, ey, eth = e[..., 0], e[..., 1], e[..., 2]
        lateral = ey * np.sinc(eth / np.pi) if self.nonlinear else ey
        v = v_ref * np.cos(eth) + k13 * ex
        omega = w_ref + self.beta * v_ref * lateral + k13 * eth
        return v, omega

    def wheel_map(self, wheels: NDArray, slip_est: NDArray) -> NDArray:
        """The wheel speeds sent for the slip-free ones: unchanged (no slip knowledge)."""
        return wheels

    def kernel_law(self) -> KernelLaw | None:
        """The compiled kernel's description of this law (None for a kind it does not know)."""
        if self.name not in KIND:
            return None
        return KernelLaw.of(self.name, scalars=(self.zeta, self.beta, 0.0, 0.0))

    def __call__(self, e: NDArray, ref: NDArray, slip_est: NDArray) -> Command:
        v, omega = self.body_command(e, ref)
        wheels = self.wheel_map(wheels_from_v_omega(v, omega, self.wheel_base), slip_est)
        return Command(wheels, virtual_inputs(wheels, ref, slip_est, self.wheel_base))


@register(
    "canudas",
    params=BaselineParams,
    rank=10,
    color="#d62728",
    summary="Canudas de Wit et al. [8], linear, no slip knowledge.",
)
def _canudas(params: BaselineParams, ctx: LawContext) -> Canudas:
    return Canudas(ctx.wheel_base, params.zeta, params.beta)


@register(
    "canudas_nonlinear",
    params=BaselineParams,
    rank=20,
    color="#ff7f0e",
    linestyle="--",
    summary="[8] with sin(e_theta)/e_theta (Ramsete form), no slip knowledge.",
)
def _canudas_nonlinear(params: BaselineParams, ctx: LawContext) -> Canudas:
    return Canudas(ctx.wheel_base, params.zeta, params.beta, nonlinear=True)
