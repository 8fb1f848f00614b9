"""Sensor models of a differential-drive robot: wheel encoders, a gyro, a ground-speed source.

Pure maths, batched over runs (leading axis), fixed size per step.  The only randomness is the
counter-based noise of :mod:`slipbench.closedloop.engine.noise` (:func:`sensor_noise`), or
arrays passed in.  The sensors see the true motion of sample ``k``, the interval
``[t_k, t_k+1)`` of length ``T_m`` over which the plant holds the rim speeds ``w`` [m/s] and
the slips ``i`` [-], so that (the paper's model (3))

    v = ((1 - i_r) w_r + (1 - i_l) w_l) / 2          ground speed [m/s]
    omega = ((1 - i_r) w_r - (1 - i_l) w_l) / b      yaw rate [rad/s]

(:func:`kinematic_truth`; a physical plant measures ``v`` and ``omega`` itself).  The
measurements of sample ``k`` (:class:`Measurements`) are complete at ``t_k+1``: an estimate
made from them is the slip *of sample k*, which a controller can use from sample ``k + 1`` on.

The models (:func:`sense`):

- **Encoders** (:class:`Encoders`): each wheel's angle ``phi`` [rad] advances by ``w T_m / r``
  per sample and is read as ``c = floor(phi N_c / 2 pi)`` counts; the measured rim speed is the
  count difference, ``w_hat = (c_k+1 - c_k) (2 pi / N_c) r / T_m``.  Its error is below one
  count per sample, ``|w_hat - w| < 2 pi r / (N_c T_m)`` (:meth:`Encoders.speed_error_bound`).
- **Gyro** (:class:`Gyro`): samples the yaw rate at its own rate ``f_g`` (at ``t = j / f_g``,
  ``j = 0, 1, ...``), each sample ``omega + beta + n`` with a constant bias ``beta`` and white
  noise ``n ~ N(0, sigma_g^2)``, clipped to ``[-bound, bound]`` when a bound is given.  Sample
  ``k`` delivers the mean of the ``m_k`` gyro samples that fall into it (one draw, of standard
  deviation ``sigma_g / sqrt(m_k)``, the exact law of the mean of ``m_k`` Gaussian samples);
  with ``m_k = 0`` it holds the last value and says it is stale (``gyro_samples == 0``).
- **Speed source** (:class:`SpeedSource`): GNSS Doppler or a visual or lidar odometry's body
  velocity, both a measurement of the forward ground speed ``v``, with its own rate (as the
  gyro: the mean of the source's samples in a control sample, held and marked invalid between),
  a latency of ``L`` samples (the value of sample ``k`` arrives with sample ``k + L``), noise
  as the gyro's, and dropouts: each measurement is lost with probability ``p``, decided by a
  counter-based uniform draw of the sample it describes.

Slip from these: the gyro gives ``b omega = (1 - i_r) w_r - (1 - i_l) w_l`` and the speed
source ``2 v = (1 - i_r) w_r + (1 - i_l) w_l``; with the encoders' ``w`` both slips follow when
both wheels turn.  :func:`slip_rank` gives the rank of this map and says where it fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.engine.noise import normal_pair, philox4x32, seed_key, uniform_pair
from slipbench.design import model

__all__ = [
    "GYRO_NOISE_CHANNEL",
    "SPEED_DROPOUT_PAIR",
    "SPEED_NOISE_CHANNEL",
    "Encoders",
    "Gyro",
    "Measurements",
    "SensorNoise",
    "SensorState",
    "Sensors",
    "SpeedSource",
    "initial_state",
    "kinematic_truth",
    "samples_in",
    "sense",
    "sensor_noise",
    "slip_rank",
]

#: Channels of :func:`~slipbench.closedloop.engine.noise.normals`' counter layout that the
#: sensors draw from: the closed loop uses channels 0-6 (pairs 0-3), the sensors pair 4 (its
#: two normals: the gyro's and the speed source's noise) and pair 5 (the first 64 bits of its
#: block: the speed source's dropout uniform).
GYRO_NOISE_CHANNEL, SPEED_NOISE_CHANNEL = 8, 9
SPEED_DROPOUT_PAIR = 5

#: Relative tolerance of :func:`samples_in` on ``t f`` (a sample at ``t_k`` up to rounding
#: belongs to sample ``k``).
_RATE_TOL = 1e-9


@dataclass(frozen=True)
class Encoders:
    """Incremental wheel encoders.

    Attributes
    ----------
    counts_per_revolution : int
        N_c [counts/rev], the edges counted per wheel turn (4 times the lines of a quadrature
        encoder).
    wheel_radius : float
        r [m]: the rim speed ``w`` [m/s] turns the wheel by ``w / r`` [rad/s].
    """

    counts_per_revolution: int
    wheel_radius: float

    def __post_init__(self) -> None:
        if not self.counts_per_revolution >= 1:
            found = self.counts_per_revolution
            msg = f"Encoders.counts_per_revolution: expected >= 1, found {found}"
            raise ValueError(msg)
        if not (math.isfinite(self.wheel_radius) and self.wheel_radius > 0):
            msg = f"Encoders.wheel_radius: expected a radius > 0 [m], found {self.wheel_radius}"
            raise ValueError(msg)

    @property
    def resolution(self) -> float:
        """One count, ``2 pi / N_c`` [rad]."""
        return 2.0 * math.pi / self.counts_per_revolution

    def speed_error_bound(self, sample_time: float) -> float:
        """``2 pi r / (N_c T_m)`` [m/s]: the measured rim speed is off by less than this."""
        return self.resolution * self.wheel_radius / sample_time


@dataclass(frozen=True)
class Gyro:
    """A yaw-rate gyro.

    Attributes
    ----------
    rate : float
        f_g [Hz], its sampling rate.
    noise_std : float
        sigma_g [rad/s], the white noise of one sample.
    noise_bound : float
        Largest |noise| of one sample [rad/s] (the Gaussian is clipped to it); ``inf``: none.
    bias : float
        beta [rad/s], the constant offset of every sample.
    """

    rate: float
    noise_std: float
    noise_bound: float = math.inf
    bias: float = 0.0

    def __post_init__(self) -> None:
        _check_source("Gyro", self.rate, self.noise_std, self.noise_bound)

    @property
    def error_bound(self) -> float:
        """``|beta| + bound`` [rad/s]: the largest error of a delivered value (``inf`` without
        a noise bound, unless the noise is zero)."""
        return abs(self.bias) + _noise_bound(self.noise_std, self.noise_bound)


@dataclass(frozen=True)
class SpeedSource:
    """A ground-speed source: GNSS Doppler, or visual or lidar odometry.

    Attributes
    ----------
    rate : float
        f_s [Hz], its sampling rate.
    latency : int
        L [samples]: the value of sample ``k`` is delivered with sample ``k + L``.
    noise_std : float
        sigma_v [m/s], the white noise of one sample.
    noise_bound : float
        Largest |noise| of one sample [m/s]; ``inf``: none.
    dropout : float
        p [-], the probability that a measurement is lost (``1``: no source at all).
    """

    rate: float
    latency: int = 0
    noise_std: float = 0.0
    noise_bound: float = math.inf
    dropout: float = 0.0

    def __post_init__(self) -> None:
        _check_source("SpeedSource", self.rate, self.noise_std, self.noise_bound)
        if not (isinstance(self.latency, int | np.integer) and self.latency >= 0):
            msg = f"SpeedSource.latency: expected an integer >= 0 [samples], found {self.latency}"
            raise ValueError(msg)
        if not 0.0 <= self.dropout <= 1.0:
            msg = f"SpeedSource.dropout: expected a probability in [0, 1], found {self.dropout}"
            raise ValueError(msg)

    @property
    def error_bound(self) -> float:
        """The largest error of a delivered value [m/s] (``inf`` without a noise bound, unless
        the noise is zero)."""
        return _noise_bound(self.noise_std, self.noise_bound)


def _check_source(name: str, rate: float, std: float, bound: float) -> None:
    if not (math.isfinite(rate) and rate > 0):
        msg = f"{name}.rate: expected a positive rate [Hz], found {rate}"
        raise ValueError(msg)
    if not (math.isfinite(std) and std >= 0):
        msg = f"{name}.noise_std: expected a finite number >= 0, found {std}"
        raise ValueError(msg)
    if not bound >= 0:
        msg = f"{name}.noise_bound: expected a number >= 0 (inf: none), found {bound}"
        raise ValueError(msg)


def _noise_bound(std: float, bound: float) -> float:
    return 0.0 if std == 0.0 else float(bound)


@dataclass(frozen=True)
class Sensors:
    """The robot's sensor set and the control sample time.

    Attributes
    ----------
    encoders : Encoders
    gyro : Gyro
    speed_source : SpeedSource
    sample_time : float
        T_m [s].
    """

    encoders: Encoders
    gyro: Gyro
    speed_source: SpeedSource
    sample_time: float


@dataclass(frozen=True)
class SensorState:
    """What the sensors carry from one sample to the next (arrays only, fixed size).

    Attributes
    ----------
    angle : (runs, 2) float array
        The true wheel angles ``phi`` at ``t_k`` [rad].
    counts : (runs, 2) int64 array
        The encoder counts at ``t_k``.
    gyro : (runs,) float array
        The last gyro value delivered [rad/s] (0 before the first).
    speed : (runs,) float array
        The last speed value delivered [m/s] (0 before the first).
    pipe : (runs, L + 1) float array
        The speed source's values in flight (slot ``k mod (L + 1)`` holds sample ``k``'s) [m/s].
    pipe_valid : (runs, L + 1) bool array
        Whether each value in flight is a measurement (a source sample fell in its control
        sample and it was not dropped).
    """

    angle: NDArray
    counts: NDArray
    gyro: NDArray
    speed: NDArray
    pipe: NDArray
    pipe_valid: NDArray


@dataclass(frozen=True)
class Measurements:
    """The sensors' output of one sample ``k`` (all arrays with the run axis first).

    Attributes
    ----------
    sample : int
        k.
    encoder_speed : (runs, 2) array
        ``w_hat`` of sample ``k`` [m/s], right and left.
    gyro : (runs,) array
        The mean of the gyro samples in sample ``k`` [rad/s]; the held value when there is none.
    gyro_samples : int
        ``m_k``, the number of gyro samples in sample ``k`` (the same for every run; 0: the
        value is stale).
    speed : (runs,) array
        The speed source's value of sample ``k - L`` [m/s]; the held value where invalid.
    speed_valid : (runs,) bool array
        Where ``speed`` is a measurement (``k >= L``, a source sample fell in sample ``k - L``,
        and it was not dropped).
    speed_samples : int
        The number of the source's samples in sample ``k - L`` (0 for ``k < L``): ``speed``
        is their mean.
    """

    sample: int
    encoder_speed: NDArray
    gyro: NDArray
    gyro_samples: int
    speed: NDArray
    speed_valid: NDArray
    speed_samples: int

    @property
    def gyro_valid(self) -> NDArray:
        """(runs,) bool: where ``gyro`` is fresh (``gyro_samples > 0``)."""
        return np.full(self.gyro.shape, self.gyro_samples > 0)


@dataclass(frozen=True)
class SensorNoise:
    """The draws of one sample: standard normals and a uniform per run.

    Attributes
    ----------
    gyro, speed : (runs,) arrays
        Standard normals of the gyro's and the speed source's noise.
    dropout : (runs,) array
        Uniform in [0, 1): a speed measurement is lost where ``dropout < p``.
    """

    gyro: NDArray
    speed: NDArray
    dropout: NDArray


def sensor_noise(seed: int, sample: int, runs: int, first: int = 0) -> SensorNoise:
    """The sensors' draws of sample ``sample`` for runs ``first .. first + runs - 1``.

    Each number is a pure function of (seed, run, sample, channel), the counter layout of
    :mod:`slipbench.closedloop.engine.noise` (channels :data:`GYRO_NOISE_CHANNEL`,
    :data:`SPEED_NOISE_CHANNEL`, pair :data:`SPEED_DROPOUT_PAIR`), so a run's sensor noise
    depends neither on how many runs there are nor on the chunk that draws it, and is
    independent of the closed loop's own noise.
    """
    k0, k1 = seed_key(seed)
    run = np.arange(first, first + runs, dtype=np.uint64)
    sample_u = np.uint64(sample)
    gyro, speed = normal_pair(k0, k1, run, sample_u, GYRO_NOISE_CHANNEL // 2)
    x0, x1, _, _ = philox4x32(
        sample_u,
        run & np.uint64(0xFFFFFFFF),
        run >> np.uint64(32),
        SPEED_DROPOUT_PAIR,
        k0,
        k1,
    )
    return SensorNoise(gyro, speed, uniform_pair(x0, x1) - 1.0)


def samples_in(sample: int, rate: float, sample_time: float) -> int:
    """The number of a sensor's samples (at ``t = j / rate``, ``j = 0, 1, ...``) in the control
    sample ``[t_k, t_k+1)``, ``k = sample``; a sensor sample at ``t_k`` (up to rounding) is in
    it.  Example: 10 Hz at T_m = 0.1 s gives 1 each sample, 3 Hz gives 1, 0, 0, 1, 0, 0, 1, ..."""
    before = math.ceil(sample * sample_time * rate * (1.0 - _RATE_TOL) - _RATE_TOL)
    upto = math.ceil((sample + 1) * sample_time * rate * (1.0 - _RATE_TOL) - _RATE_TOL)
    return max(0, upto - before)


def initial_state(sensors: Sensors, runs: int, angle: NDArray | None = None) -> SensorState:
    """The sensors at ``t_0``: wheel angles ``angle`` ((runs, 2) [rad]; default 0), their
    counts, nothing delivered yet."""
    phi = np.zeros((runs, 2)) if angle is None else np.broadcast_to(angle, (runs, 2)).copy()
    slots = sensors.speed_source.latency + 1
    return SensorState(
        angle=phi,
        counts=_counts(phi, sensors.encoders),
        gyro=np.zeros(runs),
        speed=np.zeros(runs),
        pipe=np.zeros((runs, slots)),
        pipe_valid=np.zeros((runs, slots), dtype=bool),
    )


def _counts(angle: NDArray, encoders: Encoders) -> NDArray:
    return np.floor(angle / encoders.resolution).astype(np.int64)


def _mean_noise(z: NDArray, std: float, bound: float, count: int) -> NDArray:
    """The error of the mean of ``count`` clipped samples: ``clip(std z / sqrt(count))``."""
    return np.clip(std * z / math.sqrt(max(count, 1)), -bound, bound)


def sense(
    sensors: Sensors,
    state: SensorState,
    sample: int,
    rim_speed: NDArray,
    ground_speed: NDArray,
    yaw_rate: NDArray,
    noise: SensorNoise,
) -> tuple[SensorState, Measurements]:
    """The measurements of sample ``k`` from the true motion over it.

    Parameters
    ----------
    sensors : Sensors
    state : SensorState
        At ``t_k`` (:func:`initial_state` for ``k = 0``).
    sample : int
        k.
    rim_speed : (runs, 2) array
        The true rim speeds ``w`` over the sample [m/s] (their mean over it, if they change).
    ground_speed : (runs,) array
        The true forward ground speed ``v`` over the sample [m/s].
    yaw_rate : (runs,) array
        The true yaw rate ``omega`` over the sample [rad/s].
    noise : SensorNoise
        The draws of the sample (:func:`sensor_noise`).

    Returns
    -------
    (SensorState, Measurements)
        The state at ``t_k+1`` and the measurements of sample ``k``.
    """
    T = sensors.sample_time
    enc, gyro, src = sensors.encoders, sensors.gyro, sensors.speed_source
    angle = state.angle + np.asarray(rim_speed, dtype=float) * (T / enc.wheel_radius)
    counts = _counts(angle, enc)
    w_hat = (counts - state.counts) * (enc.resolution * enc.wheel_radius / T)

    m = samples_in(sample, gyro.rate, T)
    g = np.asarray(yaw_rate, dtype=float) + gyro.bias
    g = g + _mean_noise(noise.gyro, gyro.noise_std, gyro.noise_bound, m)
    g = g if m > 0 else state.gyro

    s = samples_in(sample, src.rate, T)
    v = np.asarray(ground_speed, dtype=float)
    v = v + _mean_noise(noise.speed, src.noise_std, src.noise_bound, s)
    taken = np.full(v.shape, s > 0) & ~(noise.dropout < src.dropout)
    slots = src.latency + 1
    pipe, pipe_valid = state.pipe.copy(), state.pipe_valid.copy()
    pipe[:, sample % slots] = v
    pipe_valid[:, sample % slots] = taken
    out = (sample - src.latency) % slots  # sample k - L's slot (k itself when L = 0)
    valid = pipe_valid[:, out] & (sample >= src.latency)
    speed = np.where(valid, pipe[:, out], state.speed)

    late = samples_in(sample - src.latency, src.rate, T) if sample >= src.latency else 0
    new = SensorState(angle, counts, g, speed, pipe, pipe_valid)
    return new, Measurements(sample, w_hat, g, m, speed, valid, late)


def kinematic_truth(
    rim_speed: NDArray, slip: NDArray, wheel_base: float
) -> tuple[NDArray, NDArray]:
    """The ground speed ``v`` [m/s] and yaw rate ``omega`` [rad/s] of the paper's model (3)
    (:func:`slipbench.design.model.body_velocity`) for rim speeds and slips (..., 2)."""
    vw = model.body_velocity(rim_speed, slip, wheel_base)
    return vw[..., 0], vw[..., 1]


def slip_rank(
    rim_speed: NDArray,
    gyro_valid: NDArray,
    speed_valid: NDArray,
    tol: float = 1e-9,
) -> tuple[NDArray, NDArray]:
    """The rank of the map from slip to the measurements, and its smallest singular value.

    With the rim speeds ``w`` known (encoders), each gyro value contributes the row
    ``d(b omega / 2) / d(i_r, i_l) = [-w_r, w_l] / 2`` and each speed value the row
    ``dv / d(i_r, i_l) = [-w_r, -w_l] / 2`` (both in m/s per unit slip; the gyro's scaled by
    b/2 to speak the same unit).  Over a window of samples in which the slip is constant, the
    rows of every sample stack; the slips are observable where the stack has rank 2.

    Where it fails:

    - *standing still* (``w_r = w_l = 0``): rank 0, nothing is observable;
    - *one wheel at zero speed* (``w_l = 0``, say): rank 1, that wheel's slip is undefined (it
      multiplies a zero speed), whatever the sensors;
    - *gyro without a speed source* (dropouts, a lost fix): one sample gives rank 1, only the
      difference ``(1 - i_r) w_r - (1 - i_l) w_l``.  A window helps only while the ratio
      ``w_r / w_l`` changes; on *equal wheel speeds* (driving straight) every row is
      ``w [-1, 1] / 2``, and the common slip stays unobservable however long the window;
    - *speed source without a gyro*: rank 1 per sample, and again a window helps only while
      ``w_r / w_l`` changes.

    With both a gyro and a speed value in one sample the stack is
    ``[[-w_r, w_l], [-w_r, -w_l]] / 2``, of determinant ``w_r w_l / 2``: rank 2 exactly when
    both wheels turn.

    Parameters
    ----------
    rim_speed : (..., W, 2) array
        The rim speeds of the W samples of the window [m/s] (one sample: W = 1).
    gyro_valid, speed_valid : (..., W) bool arrays
        Which samples of the window have a gyro value, a speed value.
    tol : float
        A singular value below this [m/s] counts as zero.

    Returns
    -------
    rank : (...,) int array
        0, 1 or 2.
    sigma_min : (...,) array
        The smallest singular value of the stack [m/s]: the smallest change of the measurements
        (gyro as b omega / 2) per unit change of slip; its inverse scales the slip error.
    """
    w = np.asarray(rim_speed, dtype=float)
    g = np.asarray(gyro_valid, dtype=bool)
    s = np.asarray(speed_valid, dtype=bool)
    half_r, half_l = 0.5 * w[..., 0], 0.5 * w[..., 1]
    gyro_rows = np.stack([-half_r, half_l], axis=-1) * g[..., None]  # (..., W, 2)
    speed_rows = np.stack([-half_r, -half_l], axis=-1) * s[..., None]
    stack = np.concatenate([gyro_rows, speed_rows], axis=-2)  # (..., 2 W, 2)
    # its singular values from its QR factor [[n1, r12], [0, r22]] (Gram-Schmidt on the two
    # columns): s_max s_min = n1 r22 and s_max^2 + s_min^2 = n1^2 + r12^2 + r22^2, both
    # without cancellation, so s_min is accurate to eps |J| as an SVD's (and much faster)
    c1, c2 = stack[..., 0], stack[..., 1]
    n1 = np.sqrt((c1 * c1).sum(axis=-1))
    safe = np.where(n1 > 0, n1, 1.0)
    r12 = (c1 * c2).sum(axis=-1) / safe
    resid = c2 - (r12 / safe)[..., None] * c1
    r22 = np.sqrt((resid * resid).sum(axis=-1))
    total, product = n1 * n1 + r12 * r12 + r22 * r22, n1 * r22
    s_max = np.sqrt(0.5 * (total + np.sqrt(np.maximum(total * total - 4 * product**2, 0.0))))
    s_min = product / np.where(s_max > 0, s_max, 1.0)
    rank = (s_max > tol).astype(np.int64) + (s_min > tol).astype(np.int64)
    return rank, s_min
