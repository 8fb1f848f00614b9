"""The sensors and a slip estimator as a closed loop runs them, sample by sample.

``simulation.estimator: ekf | interval`` (the ``oracle``, the default, does not come here: the
loops keep its arithmetic).  A :class:`Sensing` is what the loop carries from one sample to the
next, batched over runs; per sample ``k`` of length ``T_m`` [s]:

1. the controllers get :attr:`Sensing.estimate`, the estimator's estimate of the slip of
   sample ``k - 1`` from the measurements of samples ``0 .. k - 1`` (at ``k = 0`` its prior:
   the EKF's ``initial_slip``, the interval's midpoint of its a-priori range), which the loop
   clips into the design box (counted, as the oracle's);
2. :attr:`Sensing.bound` bounds that estimate's error on the slip of sample ``k`` per wheel:
   the half-width of the estimator's one-sample prediction (:func:`ahead`),

   - ``interval``: ``delta(k - 1) + rho T_m``, the slip moving by at most ``rho T_m`` a sample:
     guaranteed while the interval's assumptions hold (its sensors' error bounds, the slip
     rate, the a-priori range); ``inf`` from the sample on where the measurements
     contradicted the interval (``IntervalState.inconsistent``: an assumption broke, the
     guarantee is void for that run);
   - ``ekf``: ``n_sigma sqrt(P_ii(k - 1) + q^2 T_m)``, its predicted standard deviations
     times ``n_sigma`` (3): a statistical bound, **not guaranteed**;

3. after the plant's step, the sensors (:func:`~slipbench.closedloop.sensors.sense`) measure
   the true motion over sample ``k`` and the estimator steps (:func:`advance`): the estimate of
   the slip of sample ``k``, for the controllers from sample ``k + 1`` on (causal: the
   estimators' docstrings).

The true motion is the plant's: the rim speeds as the encoders count them (the wheel's angle
times the *nominal* radius, so that under a radius error, ``simulation.model_error``, they read
the rim speed the law believes), the forward ground speed and the yaw rate, means over the
sample.  A run that stopped (diverged: NaN from then on) is measured at rest (zeros), so its
estimator goes on without NaN; its traces are NaN anyway.  The sensors' noise is the
counter-based :func:`~slipbench.closedloop.sensors.sensor_noise` of (seed, run, sample),
independent of the loop's own noise and of the batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop import sensors as sn
from slipbench.closedloop.engine import estimating as est
from slipbench.closedloop.estimators import ekf, interval
from slipbench.closedloop.estimators.ekf import EkfParams, EkfState
from slipbench.closedloop.estimators.interval import IntervalParams, IntervalState

__all__ = [
    "GUARANTEED",
    "Sensing",
    "absorb",
    "advance",
    "ahead",
    "bound_label",
    "kernel_fields",
    "kinematic_motion",
    "name_of",
    "start",
    "wheel_motion",
]

#: Whether each estimator's bound is a guarantee (under its assumptions) or a statistic.
GUARANTEED = {"interval": True, "ekf": False}

_MODULES = {EkfParams: ("ekf", ekf), IntervalParams: ("interval", interval)}


@dataclass(frozen=True)
class Sensing:
    """The sensors' and the estimator's state between two samples, and what the controllers
    get at the next one (arrays with the run axis first, fixed size).

    Attributes
    ----------
    sensors : SensorState
        The sensors at the start of the next sample.
    state : EkfState or IntervalState
        The estimator's.
    estimate : (runs, 2) array
        The slip estimate for the next sample [-] (before the design-box clip).
    bound : (runs, 2) array
        Its error bound on the next sample's slip [-] (:func:`ahead`).
    """

    sensors: sn.SensorState
    state: EkfState | IntervalState
    estimate: NDArray
    bound: NDArray


def name_of(params: EkfParams | IntervalParams) -> str:
    """``"ekf"`` or ``"interval"``: the ``simulation.estimator`` of ``params``."""
    return _MODULES[type(params)][0]


def bound_label(params: EkfParams | IntervalParams) -> str:
    """What the bound is, in words: guaranteed (interval) or not (ekf)."""
    if isinstance(params, IntervalParams):
        return (
            f"delta(k) = interval half-width + rho T_m (rho = {params.slip_rate:g} /s): "
            "guaranteed under the sensors' error bounds, the slip rate and the a-priori range "
            f"[{params.slip_range[0]:g}, {params.slip_range[1]:g}]"
        )
    return (
        f"delta(k) = {params.n_sigma:g} sigma of the filter's prediction (q = "
        f"{params.slip_rate_std:g} /sqrt(s)): not guaranteed"
    )


def ahead(params: EkfParams | IntervalParams, half: NDArray) -> NDArray:
    """The bound on the next sample's slip of an estimate of half-width ``half`` (runs, 2) [-]:
    ``half + rho T_m`` (interval), ``sqrt(half^2 + n_sigma^2 q^2 T_m)`` (ekf: the half-width
    of ``P + q^2 T_m I``)."""
    T = params.sample_time
    if isinstance(params, IntervalParams):
        return half + params.slip_rate * T
    walk = (params.n_sigma * params.slip_rate_std) ** 2 * T
    return np.sqrt(half * half + walk)


def start(params: EkfParams | IntervalParams, sensors: sn.Sensors, runs: int) -> Sensing:
    """Nothing measured yet: the estimator's prior for sample 0, its bound :func:`ahead` of
    the prior's half-width (the EKF's ``n_sigma initial_std``, the interval's half range)."""
    _, module = _MODULES[type(params)]
    state = module.initial_state(params, runs)
    if isinstance(params, IntervalParams):
        estimate, half = 0.5 * (state.lo + state.hi), 0.5 * (state.hi - state.lo)
    else:
        estimate = state.slip.copy()
        half = params.n_sigma * np.sqrt(np.diagonal(state.cov, axis1=1, axis2=2))
    return Sensing(sn.initial_state(sensors, runs), state, estimate, ahead(params, half))


def kernel_fields(params: EkfParams | IntervalParams, sensors: sn.Sensors, steps: int) -> dict:
    """The compiled kernel's :class:`~slipbench.closedloop.engine.kernel.KernelScenario`
    fields of the estimator ``params`` on ``sensors`` for ``steps`` samples: its code, the
    speed source's latency, the constants and the per-sample sensor counts of
    :mod:`~slipbench.closedloop.engine.estimating`, which runs :func:`advance`'s arithmetic in
    the kernel."""
    if isinstance(params, IntervalParams):
        code, constants = est.INTERVAL, est.interval_constants(params, sensors)
    else:
        code, constants = est.EKF, est.ekf_constants(params, sensors)
    return {
        "estimator": code,
        "latency": est.check_latency(params, sensors),
        "sensing": constants,
        "sensing_counts": est.sensing_counts(sensors, steps),
    }


def _at_rest(x: NDArray) -> NDArray:
    """``x`` with the non-finite values (stopped runs) replaced by 0."""
    return np.where(np.isfinite(x), x, 0.0)


def advance(
    params: EkfParams | IntervalParams,
    sensors: sn.Sensors,
    sensing: Sensing,
    sample: int,
    rim_speed: NDArray,
    ground_speed: NDArray,
    yaw_rate: NDArray,
    noise: sn.SensorNoise,
) -> Sensing:
    """Measure sample ``sample`` and step the estimator: what the controllers get next.

    Parameters
    ----------
    params : EkfParams or IntervalParams
    sensors : Sensors
    sensing : Sensing
        After sample ``sample - 1`` (:func:`start` for 0).
    sample : int
        k.
    rim_speed : (runs, 2) array
        The rim speeds as the encoders count them, their mean over the sample [m/s].
    ground_speed, yaw_rate : (runs,) arrays
        The true forward ground speed [m/s] and yaw rate [rad/s], means over the sample.
    noise : SensorNoise
        The sensors' draws of the sample (:func:`~slipbench.closedloop.sensors.sensor_noise`).

    Returns
    -------
    Sensing
        Its estimate is the slip of sample ``k``, its bound that estimate's on sample
        ``k + 1``.
    """
    state, m = sn.sense(
        sensors,
        sensing.sensors,
        sample,
        _at_rest(rim_speed),
        _at_rest(ground_speed),
        _at_rest(yaw_rate),
        noise,
    )
    est_state, estimate, bound = absorb(params, sensing.state, m)
    return Sensing(state, est_state, estimate, bound)


def absorb(
    params: EkfParams | IntervalParams, state: EkfState | IntervalState, m: sn.Measurements
) -> tuple[EkfState | IntervalState, NDArray, NDArray]:
    """Step the estimator on the measurements ``m`` of one sample, from the simulated sensors
    (:func:`advance`) or a recording (:mod:`.replay`).

    Returns
    -------
    (state, estimate, bound)
        The estimator's state; its estimate (runs, 2) [-] of the slip of sample ``m.sample``;
        that estimate's bound on the next sample's slip (:func:`ahead`; ``inf`` for an
        interval whose assumptions broke, from then on).
    """
    _, module = _MODULES[type(params)]
    est_state, estimate, half = module.step(params, state, m)
    bound = ahead(params, half)
    if isinstance(params, IntervalParams):  # an assumption broke: no bound from then on
        bound = np.where(est_state.inconsistent[:, None], np.inf, bound)
    return est_state, estimate, bound


def kinematic_motion(
    rim_speed: NDArray, slip: NDArray, wheel_base: float, scale: NDArray
) -> tuple[NDArray, NDArray, NDArray]:
    """The sensors' truth on the kinematic plant (3): the encoders' rim speeds (the true ones
    ``rim_speed`` (runs, 2) [m/s] over the radius scales ``scale`` (2,)), and the ground speed
    and yaw rate of :func:`~slipbench.closedloop.sensors.kinematic_truth` with the true slip
    and the plant's wheel base [m]."""
    v, omega = sn.kinematic_truth(rim_speed, slip, wheel_base)
    return rim_speed / scale, v, omega


def wheel_motion(
    rim_distance: NDArray,
    ground_distance: NDArray,
    turn: NDArray,
    sample_time: float,
    scale: NDArray,
) -> tuple[NDArray, NDArray, NDArray]:
    """The sensors' truth on a physical plant over a sample: the encoders' rim speeds from each
    wheel's rim distance (runs, 2) [m] (over T_m and the radius scales ``scale`` (2,)), the
    forward ground speed, the mean of the wheels' ground distances along their heading over
    T_m, and the yaw rate, the heading's change ``turn`` (runs,) [rad] over T_m."""
    T = float(sample_time)
    rims = rim_distance / (T * np.asarray(scale, dtype=float))
    v = 0.5 * (ground_distance[:, 0] + ground_distance[:, 1]) / T
    return rims, v, turn / T
