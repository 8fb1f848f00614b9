"""The controller call signature."""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray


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
    """A batched tracking law; see :mod:`slipbench.closedloop.controllers`."""

    name: str

    def __call__(self, e: NDArray, ref: NDArray, slip_est: NDArray) -> Command: ...


def wheels_from_v_omega(v: NDArray, omega: NDArray, wheel_base: float) -> NDArray:
    """Slip-free inverse kinematics: ``v_r = v + b omega / 2``, ``v_l = v - b omega / 2``."""
    half = 0.5 * wheel_base * omega
    return np.stack([v + half, v - half], axis=-1)
