"""The oracle: the true slip plus clipped Gaussian noise, clipped into the design box.

Today's rule of the closed loop (:mod:`slipbench.closedloop.simulate`, step 2, and its twin in
the compiled kernel): per sample and wheel,

    raw = i + clip(sigma z, -bound, bound)
    i_hat = clip(raw, i^m, i^M)

with ``z`` the run's standard normals of the columns ``slip_r, slip_l``
(:data:`~slipbench.closedloop.simulate.NOISE_COLUMNS`), ``sigma`` =
``simulation.noise.slip_std``, ``bound`` = ``simulation.noise.slip_error_bound`` (``inf``
when unset) and ``[i^m, i^M]`` = ``design.slip``.  :func:`estimate` is that arithmetic,
operation for operation, so that its result is the closed loop's ``Traces.slip_est`` bit for
bit (tested against :func:`~slipbench.closedloop.simulate.simulate`); the closed loop is to
call it when the estimators are wired in.

No robot has this estimator: it reads the true slip.  Its half-width is ``bound``: the error
is at most ``bound`` while the true slip lies in the design box (the box clip then only moves
the estimate towards it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "OracleMeasurements",
    "OracleParams",
    "OracleState",
    "estimate",
    "initial_state",
    "step",
]


@dataclass(frozen=True)
class OracleParams:
    """The oracle's noise and the design box.

    Attributes
    ----------
    slip_std : float
        sigma [-], the standard deviation of the estimate's error before its clip.
    slip_bounds : (float, float)
        ``[i^m, i^M]`` [-], the design's slip range.
    slip_error_bound : float
        The clip of the error [-]; ``inf``: none.
    """

    slip_std: float
    slip_bounds: tuple[float, float]
    slip_error_bound: float = math.inf


@dataclass(frozen=True)
class OracleState:
    """What the oracle counts from one sample to the next.

    Attributes
    ----------
    clipped : (runs,) int64 array
        The (sample, wheel) estimates the design-box clip moved so far (``Traces.slip_clipped``).
    """

    clipped: NDArray


@dataclass(frozen=True)
class OracleMeasurements:
    """What the oracle reads in one sample.

    Attributes
    ----------
    slip : (runs, 2) array
        The true slips ``i_r, i_l`` [-].
    normals : (runs, 2) array
        The run's standard normals of the columns ``slip_r, slip_l``.
    """

    slip: NDArray
    normals: NDArray


def estimate(
    slip: NDArray, normals: NDArray, std: float, bound: float, lo: float, hi: float
) -> tuple[NDArray, NDArray]:
    """The oracle's estimate of slips (..., 2) [-] and where the design-box clip moved it.

    ``clip(slip + clip(std normals, -bound, bound), lo, hi)``, in the closed loop's order of
    operations; returns ``(estimate, moved)``, ``moved`` a bool array of the same shape.
    """
    raw = slip + np.clip(std * normals, -bound, bound)
    est = np.clip(raw, lo, hi)
    return est, est != raw


def initial_state(runs: int) -> OracleState:
    """No clip counted yet."""
    return OracleState(np.zeros(runs, dtype=np.int64))


def step(
    params: OracleParams, state: OracleState, m: OracleMeasurements
) -> tuple[OracleState, NDArray, NDArray]:
    """One sample: ``(state, estimate (runs, 2), half_width (runs, 2))``, the half-width being
    ``slip_error_bound`` (inf when unset)."""
    lo, hi = params.slip_bounds
    est, moved = estimate(m.slip, m.normals, params.slip_std, params.slip_error_bound, lo, hi)
    clipped = state.clipped + moved[:, 0] + moved[:, 1]
    half = np.full(est.shape, float(params.slip_error_bound))
    return OracleState(clipped), est, half
