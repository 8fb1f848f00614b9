"""The last L + 1 samples of encoder and gyro measurements, for a speed source L samples late.

A ring buffer of fixed size: the measurements of sample ``k`` go to slot ``k mod (L + 1)``, so
that when the speed of sample ``k - L`` arrives with sample ``k``, the encoder speeds and gyro
value of the same sample are in slot ``(k - L) mod (L + 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.sensors import Measurements

__all__ = ["History", "delayed", "empty", "push"]


@dataclass(frozen=True)
class History:
    """Measurements of the last L + 1 samples.

    Attributes
    ----------
    encoder_speed : (runs, L + 1, 2) array
        ``w_hat`` [m/s] per slot.
    gyro : (runs, L + 1) array
        The gyro's value [rad/s] per slot.
    gyro_samples : (L + 1,) int64 array
        Its number of gyro samples per slot (0: stale).
    """

    encoder_speed: NDArray
    gyro: NDArray
    gyro_samples: NDArray


def empty(runs: int, latency: int) -> History:
    """A history of ``latency + 1`` slots holding nothing (zero speeds, stale gyro)."""
    slots = int(latency) + 1
    return History(np.zeros((runs, slots, 2)), np.zeros((runs, slots)), np.zeros(slots, np.int64))


def push(history: History, m: Measurements) -> History:
    """The history with sample ``m.sample``'s encoder speeds and gyro value in its slot."""
    slot = m.sample % history.gyro_samples.shape[0]
    enc, gyro = history.encoder_speed.copy(), history.gyro.copy()
    count = history.gyro_samples.copy()
    enc[:, slot] = m.encoder_speed
    gyro[:, slot] = m.gyro
    count[slot] = m.gyro_samples
    return History(enc, gyro, count)


def delayed(history: History, sample: int, latency: int) -> tuple[NDArray, NDArray, int]:
    """Sample ``sample - latency``'s encoder speeds (runs, 2), gyro value (runs,) and number
    of gyro samples, from a history that holds it (``sample >= latency``, pushed)."""
    slot = (sample - latency) % history.gyro_samples.shape[0]
    return history.encoder_speed[:, slot], history.gyro[:, slot], int(history.gyro_samples[slot])
