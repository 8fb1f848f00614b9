"""The Canudas de Wit et al. [8] linear tracking law, and its nonlinear (Ramsete) form: the
numpy law (:class:`Canudas`) and the compiled kernel's (:func:`canudas_kernel`), side by side."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from slipbench.closedloop.controllers.base import Command, ControllerContext
from slipbench.closedloop.controllers.registry import register
from slipbench.closedloop.engine.laws import E0, E1, E2, KernelLaw, body_command, kernel_law
from slipbench.closedloop.engine.maths import sin_cos, sinc
from slipbench.design.model import virtual_inputs, wheels_from_v_omega
from slipbench.fields import Positive, StrictModel

__all__ = ["BaselineParams", "Canudas", "canudas_kernel"]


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
        """The compiled kernel's description of this law (:func:`canudas_kernel`); None for a
        subclass, which may change it."""
        if type(self) is not Canudas:
            return None
        return self.kernel_form(compensate=False)

    def kernel_form(self, compensate: bool) -> KernelLaw:
        """The :func:`canudas_kernel` law of these gains, its wheels divided by (1 - i_est)
        when ``compensate``."""
        flags = (1.0 if self.nonlinear else 0.0, 1.0 if compensate else 0.0)
        return KernelLaw.of("canudas", scalars=(self.zeta, self.beta, *flags))

    def __call__(self, e: NDArray, ref: NDArray, slip_est: NDArray) -> Command:
        v, omega = self.body_command(e, ref)
        wheels = self.wheel_map(wheels_from_v_omega(v, omega, self.wheel_base), slip_est)
        return Command(wheels, virtual_inputs(wheels, ref, slip_est, self.wheel_base))


@kernel_law("canudas")
def canudas_kernel(law, V, m, b, r0, r1):
    """The kernel law of :class:`Canudas` (see :mod:`slipbench.closedloop.engine.laws`): rows
    O0..O3 of the block's ``m`` runs; ``law.scalars`` = (zeta, beta, nonlinear, compensate),
    the last two 0 or 1 (:meth:`Canudas.kernel_form`)."""
    v_ref = 0.5 * (r0 + r1)
    w_ref = (r0 - r1) / b
    zeta, beta = law.scalars[0], law.scalars[1]
    k13 = 2.0 * zeta * np.sqrt(w_ref**2 + beta * v_ref**2)
    comp = law.scalars[3] != 0.0
    if law.scalars[2] != 0.0:  # nonlinear: e_y sin(e_theta) / e_theta
        for j in range(m):
            e0, e1, e2 = V[E0, j], V[E1, j], V[E2, j]
            _, c = sin_cos(e2)
            v = v_ref * c + k13 * e0
            omega = w_ref + beta * v_ref * (e1 * sinc(e2 / np.pi)) + k13 * e2
            body_command(V, j, v, omega, comp, b, r0, r1)
        return
    for j in range(m):
        e0, e1, e2 = V[E0, j], V[E1, j], V[E2, j]
        _, c = sin_cos(e2)
        v = v_ref * c + k13 * e0
        omega = w_ref + beta * v_ref * e1 + k13 * e2
        body_command(V, j, v, omega, comp, b, r0, r1)


@register(
    "canudas",
    params=BaselineParams,
    rank=10,
    reference="[8]",
    summary="Canudas de Wit et al. [8], linear, no slip knowledge.",
)
def _canudas(params: BaselineParams, ctx: ControllerContext) -> Canudas:
    return Canudas(ctx.wheel_base, params.zeta, params.beta)


@register(
    "canudas_nonlinear",
    params=BaselineParams,
    rank=20,
    summary="[8] with sin(e_theta)/e_theta (Ramsete form), no slip knowledge.",
)
def _canudas_nonlinear(params: BaselineParams, ctx: ControllerContext) -> Canudas:
    return Canudas(ctx.wheel_base, params.zeta, params.beta, nonlinear=True)
