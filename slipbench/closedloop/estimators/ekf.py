"""An extended Kalman filter on the two slips, from encoders, a gyro and a speed source.

Why slip alone and not pose and slip.  The sensors of :mod:`slipbench.closedloop.sensors`
measure the body's velocity directly: the gyro ``omega`` and the speed source ``v``.  Given the
encoders' rim speeds ``w``, both are *linear* in the slip,

    b omega = (1 - i_r) w_r - (1 - i_l) w_l,    2 v = (1 - i_r) w_r + (1 - i_l) w_l,

so the pose, the integral of ``(v, omega)``, carries no information on the slip that these
measurements do not (it would with a *position* source, GNSS fixes without Doppler, which is
not modelled).  A pose-and-slip filter would carry three more states, a 5 x 5 covariance and
the heading's nonlinearity for nothing, while the controllers keep their own pose measurement.
The reduced filter's state is ``x = (i_r, i_l)`` with a 2 x 2 covariance ``P``: a few dozen
flops per step, closed-form scalar updates, no matrix inverse, fixed size, which is what the
compiled kernel and the exported C need.

It is *extended* because the rim speeds in the measurement model are themselves measured:
``w = w_hat + e_w`` with the encoder error ``e_w`` (quantisation, variance ``sigma_w^2``).
Linearised at the estimate, the encoder error adds ``J_w sigma_w^2 J_w^T`` to the measurement
variance, with ``J_w`` the model's Jacobian in ``w``, which depends on the state: for the gyro
``J_w = [1 - i_r, -(1 - i_l)] / b``, for the speed ``J_w = [1 - i_r, 1 - i_l] / 2``.

Per sample ``k`` (units: slip [-], time [s]):

1. *predict*, the slips a random walk of density ``q`` [1/sqrt(s)]:
   ``P <- P + q^2 T_m I``;
2. *gyro* (where the sample has ``m >= 1`` gyro samples): ``y = omega_hat - beta`` [rad/s],
   ``h = ((1 - i_r) w_r - (1 - i_l) w_l) / b``, ``H = [-w_r, w_l] / b``,
   ``R = sigma_g^2 / m + sigma_w^2 ((1 - i_r)^2 + (1 - i_l)^2) / b^2``;
3. *speed* (where valid; the value of sample ``k - L``, with ``w`` of that sample from
   :mod:`.history`): ``y = v_hat`` [m/s], ``h = ((1 - i_r) w_r + (1 - i_l) w_l) / 2``,
   ``H = -[w_r, w_l] / 2``, ``R = sigma_v^2 / s + sigma_w^2 ((1 - i_r)^2 + (1 - i_l)^2) / 4 +
   L q^2 T_m H H^T`` (the last term: the slip's walk over the L samples of latency, treated as
   measurement noise, an approximation that is exact for ``L = 0``);
4. each scalar update: ``S = H P H^T + R``, ``K = P H^T / S``, ``x <- x + K (y - h)``,
   ``P <- (I - K H) P (I - K H)^T + K R K^T`` (Joseph's form: P stays symmetric and PSD).

The gyro's bias ``beta`` is taken as known (calibrated at standstill, where ``omega = 0``):
with it in the state, a constant bias and a slip difference are indistinguishable on a straight
line (:func:`~slipbench.closedloop.sensors.slip_rank`).  The half-width returned is
``n_sigma sqrt(P_ii)``: a statistical bound, not a guarantee (:mod:`.interval` gives one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.engine.estimating import ekf_update
from slipbench.closedloop.estimators import history
from slipbench.closedloop.estimators.history import History
from slipbench.closedloop.sensors import Measurements, Sensors

__all__ = ["EkfParams", "EkfState", "initial_state", "step"]


@dataclass(frozen=True)
class EkfParams:
    """The filter's model.

    Attributes
    ----------
    wheel_base : float
        b [m].
    sample_time : float
        T_m [s].
    slip_rate_std : float
        q [1/sqrt(s)]: each slip is a random walk whose variance grows by ``q^2 T_m`` a sample.
    encoder_speed_std : float
        sigma_w [m/s] of a measured rim speed.
    gyro_std : float
        sigma_g [rad/s] of one gyro sample.
    speed_std : float
        sigma_v [m/s] of one speed sample.
    gyro_bias : float
        beta [rad/s], the gyro's calibrated bias (subtracted).
    latency : int
        L [samples] of the speed source.
    initial_slip : (float, float)
        The prior mean of ``(i_r, i_l)`` [-].
    initial_std : float
        The prior standard deviation of each slip [-].
    n_sigma : float
        The half-width returned, in standard deviations.
    """

    wheel_base: float
    sample_time: float
    slip_rate_std: float
    encoder_speed_std: float
    gyro_std: float
    speed_std: float
    gyro_bias: float = 0.0
    latency: int = 0
    initial_slip: tuple[float, float] = (0.0, 0.0)
    initial_std: float = 0.2
    n_sigma: float = 3.0

    @classmethod
    def from_sensors(
        cls, sensors: Sensors, wheel_base: float, slip_rate_std: float, **options
    ) -> EkfParams:
        """The filter matched to ``sensors``: their noise, the gyro's bias, the latency, and
        the encoders' quantisation as a white error of one count's difference over a
        uniform phase, ``sigma_w = 2 pi r / (N_c T_m) / sqrt(6)``."""
        T = sensors.sample_time
        return cls(
            wheel_base=float(wheel_base),
            sample_time=T,
            slip_rate_std=float(slip_rate_std),
            encoder_speed_std=sensors.encoders.speed_error_bound(T) / math.sqrt(6.0),
            gyro_std=sensors.gyro.noise_std,
            speed_std=sensors.speed_source.noise_std,
            gyro_bias=sensors.gyro.bias,
            latency=sensors.speed_source.latency,
            **options,
        )


@dataclass(frozen=True)
class EkfState:
    """The filter's estimate, its covariance and its memory (arrays only, fixed size).

    Attributes
    ----------
    slip : (runs, 2) array
        The estimate ``(i_r, i_l)`` [-].
    cov : (runs, 2, 2) array
        Its covariance ``P`` [-].
    history : History
        The last L + 1 samples' encoder speeds (for the late speed).
    """

    slip: NDArray
    cov: NDArray
    history: History


def initial_state(params: EkfParams, runs: int) -> EkfState:
    """The prior: ``initial_slip`` with covariance ``initial_std^2 I``, for every run."""
    x = np.broadcast_to(np.asarray(params.initial_slip, dtype=float), (runs, 2)).copy()
    P = np.broadcast_to(np.eye(2) * params.initial_std**2, (runs, 2, 2)).copy()
    return EkfState(x, P, history.empty(runs, params.latency))


def _update(
    x: NDArray, P: NDArray, H: NDArray, innovation: NDArray, R: NDArray, use: NDArray
) -> tuple[NDArray, NDArray]:
    """One batched scalar measurement update in Joseph's form, where ``use``: the arithmetic
    of :func:`~slipbench.closedloop.engine.estimating.ekf_update` (one source with the
    compiled kernel) on the runs' columns."""
    x0, x1, p00, p01, p10, p11 = ekf_update(
        x[:, 0], x[:, 1], P[:, 0, 0], P[:, 0, 1], P[:, 1, 0], P[:, 1, 1],
        H[:, 0], H[:, 1], innovation, R, use,
    )  # fmt: skip
    return np.stack([x0, x1], axis=-1), np.stack(
        [np.stack([p00, p01], axis=-1), np.stack([p10, p11], axis=-1)], axis=-2
    )


def step(params: EkfParams, state: EkfState, m: Measurements) -> tuple[EkfState, NDArray, NDArray]:
    """One sample: ``(state, estimate (runs, 2), half_width (runs, 2))`` (module docstring).

    The estimate is the slip of sample ``m.sample`` [-]; the half-width ``n_sigma sqrt(P_ii)``.
    """
    b, T, L = params.wheel_base, params.sample_time, params.latency
    walk = params.slip_rate_std**2 * T
    var_w = params.encoder_speed_std**2
    x, P = state.slip, state.cov + walk * np.eye(2)
    hist = history.push(state.history, m)

    runs = x.shape[0]
    if m.gyro_samples > 0:
        w = m.encoder_speed
        g = 1.0 - x
        h = (g[:, 0] * w[:, 0] - g[:, 1] * w[:, 1]) / b
        H = np.stack([-w[:, 0], w[:, 1]], axis=-1) / b
        R = params.gyro_std**2 / m.gyro_samples + var_w * (g * g).sum(axis=-1) / (b * b)
        y = m.gyro - params.gyro_bias
        x, P = _update(x, P, H, y - h, R, np.ones(runs, dtype=bool))
    if m.speed_samples > 0 and m.speed_valid.any():
        w, _, _ = history.delayed(hist, m.sample, L)
        g = 1.0 - x
        h = 0.5 * (g[:, 0] * w[:, 0] + g[:, 1] * w[:, 1])
        H = -0.5 * w
        R = (
            params.speed_std**2 / m.speed_samples
            + 0.25 * var_w * (g * g).sum(axis=-1)
            + L * walk * (H * H).sum(axis=-1)
        )
        x, P = _update(x, P, H, m.speed - h, R, m.speed_valid)
    half = params.n_sigma * np.sqrt(np.maximum(np.diagonal(P, axis1=1, axis2=2), 0.0))
    return EkfState(x, P, hist), x, half
