"""The controller call signature (:class:`Controller`), and what a controller is built from
(:class:`ControllerContext`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol

from numpy.typing import NDArray

__all__ = ["Command", "Controller", "ControllerContext"]


class Command(NamedTuple):
    """A batch of controller outputs.

    Attributes
    ----------
    wheels : (n, 2) array
        Commanded wheel speeds ``[v_r, v_l]`` before saturation [m/s].
    u : (n, 2) array
        Virtual inputs ``[u_1, u_2]`` of (8)(9) [m/s, rad/s] under the estimated slip.
    """

    wheels: NDArray
    u: NDArray


class Controller(Protocol):
    """A simulator's controller: a batched tracking law, ``controller(e, ref, slip_est) ->
    Command``, made by the registry's factory from a :class:`ControllerContext` (see
    :mod:`slipbench.closedloop.controllers`); its kernel form is ``kernel_law()``, a
    :class:`~slipbench.closedloop.engine.laws.KernelLaw`."""

    name: str

    def __call__(self, e: NDArray, ref: NDArray, slip_est: NDArray) -> Command: ...


@dataclass(frozen=True, eq=False)
class ControllerContext:
    """What a controller is built from: the design's plain numbers a registry factory may use
    (``factory(params, context) -> Controller``); not a law itself.

    Attributes
    ----------
    wheel_base, sample_time, max_wheel_speed : float
        b [m], T_m [s], v^M [m/s].
    model : {"paper", "jacobian"}
        The LPV linearisation of the design.
    gains : (16, 2, 3) array or None
        Certified vertex gains (None when no design is at hand).
    vertices : (16, 4) array
        Gamma vertices.
    fixed_gain : (2, 3) array or None
        The certified unscheduled gain (``lmi_fixed``), None when there is none.
    fixed_status : str
        ``certified``, or why there is no fixed gain.
    """

    wheel_base: float
    sample_time: float
    max_wheel_speed: float
    model: str
    gains: NDArray | None
    vertices: NDArray
    fixed_gain: NDArray | None = None
    fixed_status: str = "not solved"

    @classmethod
    def from_gains(cls, gains) -> ControllerContext:
        """What a controller factory needs of a certified design.

        Parameters
        ----------
        gains : CertifiedGains
            A :class:`slipbench.design.gains.CertifiedGains` (read by its attributes ``spec``,
            ``gains``, ``vertices`` and ``fixed``; the closed loop imports nothing of design/).
        """
        s = gains.spec
        fixed = gains.fixed
        return cls(
            s.wheel_base,
            s.sample_time,
            s.max_wheel_speed,
            s.model,
            gains.gains,
            gains.vertices,
            fixed_gain=fixed.gain if fixed is not None and fixed.certified else None,
            fixed_status=_fixed_status(fixed),
        )


def _fixed_status(fixed) -> str:
    """``certified``, or why a design has no unscheduled gain (``fixed``: a FixedDesign or
    None)."""
    if fixed is None:
        return (
            "not stored in this artefact (written before slipbench.gains/2; re-run synth --force)"
        )
    if fixed.certified:
        return "certified"
    return f"{fixed.status}: {fixed.reason}"
