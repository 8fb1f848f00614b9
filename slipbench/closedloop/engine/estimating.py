"""The sensors and the slip estimators (``ekf``, ``interval``) as the compiled kernel runs them,
and the estimators' maths written once for both engines.

**One source.**  :func:`ekf_update` (one scalar measurement update of the Kalman filter in
Joseph's form), :func:`interval_product` and :func:`interval_contract` (the set-membership
contraction of one sample) are plain arithmetic marked
:func:`~slipbench.closedloop.engine.inlined.inlined`, with selects for branches: the numpy
steps of :mod:`slipbench.closedloop.estimators.ekf` and ``.interval`` call them on the runs'
columns (arrays), the kernel on one run's scalars, from the same lines (as the maths of
:mod:`~slipbench.closedloop.engine.maths`).

**The kernel's step.**  A kernel block keeps, besides its scratch ``V``, an estimator scratch
``E`` (:data:`EROWS` x runs, rows below), the estimator's history of the last L + 1 samples
``HIST`` (slots x 3 x runs: encoder speeds and gyro value), the speed source's values in flight
``PIPE`` (slots x 2 x runs: value, valid) and the gyro sample counts of the history's slots
``HC`` (slots,), all fixed size and allocated by the block.  Per sample ``k`` the kernel

1. serves ``E[NEXT0:NEXT0 + 2]`` as the slip estimate (clipped into the design box, as the
   oracle's) and, in :func:`score`, ``E[BOUND0:BOUND0 + 2]`` as its bound (copied to
   ``SERVED``, the trace's ``slip_bound``), streaming :data:`ESTIMATOR_SUM_COLUMNS`;
2. puts the true motion of the sample in rows ``RIM0, RIM1, VEL, YAW``
   (:func:`kinematic_truth` before the kinematic plant's step, from the applied speeds, the
   motor at the sample's start and the true slip; :func:`traction_truth` after the traction
   plant's, from its rim and ground distances and the heading's change);
3. calls :func:`advance`: the sensors measure the sample (the counter-based draws of
   :func:`~slipbench.closedloop.sensors.sensor_noise`, computed here) and the estimator steps,
   writing the estimate and bound for sample ``k + 1``.

This is :func:`slipbench.closedloop.estimators.sensing.advance` run by run, operation for
operation, so the traces agree with the numpy loop's to the engines' 1e-12 contract
(tests/closedloop/engine/test_kernel.py).  Each loop over the block's runs is branch-free;
what no run needs is not computed (the dropout's draw where the source drops nothing, the
late speed's contraction without latency).  Not computed here: the interval's
``unobservable`` flag (no trace or metric reads it in a simulation; the exported C and the
numpy step keep it).

This module imports no numba.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop import sensors as sn
from slipbench.closedloop.engine.inlined import inlined
from slipbench.closedloop.engine.maths import clip, select
from slipbench.closedloop.engine.noise import normal_pair, philox4x32, uniform_pair
from slipbench.closedloop.traces import ESTIMATOR_SUM_COLUMNS

__all__ = [
    "EKF",
    "EROWS",
    "INTERVAL",
    "NONE",
    "advance",
    "ekf_update",
    "interval_contract",
    "interval_product",
    "kinematic_truth",
    "none_fields",
    "score",
    "start",
    "traction_truth",
]

#: ``KernelScenario.estimator``: no estimator (the oracle), the EKF, the interval.
NONE, EKF, INTERVAL = 0, 1, 2

# rows of E: the sensors' state; the estimator's (EKF: slip and covariance; interval: the
# intervals and whether they were contradicted); the estimate and bound for the next sample;
# the bound served this sample; the sample's true motion and heading at its start; the sums
ANG0, ANG1, CNT0, CNT1, GHELD, SHELD = range(6)
X0, X1, P00, P01, P11 = range(6, 11)
LO0, LO1, HI0, HI1, BAD = range(6, 11)
NEXT0, NEXT1, BOUND0, BOUND1, SERVED0, SERVED1 = range(11, 17)
RIM0, RIM1, VEL, YAW, TH0 = range(17, 22)
# the sample's measurements: encoder speeds, gyro, speed, whether the speed is valid
MW0, MW1, MG, MS, MV = range(22, 27)
SUM0 = 27
N_SUMS = len(ESTIMATOR_SUM_COLUMNS)
EROWS = SUM0 + N_SUMS

# KernelScenario.sensing: the sensors' constants, then the estimator's (each as the numpy step
# computes it from its parameters, so both engines use the same bits)
(T_OVER_R, RESOLUTION, COUNT_SPEED, GYRO_BIAS, GYRO_STD, GYRO_BOUND) = range(6)
(SPEED_STD, SPEED_BOUND, DROPOUT, WHEEL_BASE) = range(6, 10)
# the EKF's
(WALK, VAR_W, GYRO_VAR, SPEED_VAR, LATE_WALK, N_SIGMA, AHEAD_WALK) = range(10, 17)
(EKF_BIAS, PRIOR0, PRIOR1, PRIOR_VAR) = range(17, 21)
# the interval's
(EPS_W, EPS_G, EPS_V, GROW, LATE_GROW, SLIP_LO, SLIP_HI, MARGIN, SWEEPS) = range(10, 19)
N_SENSING = 21

SUM_SAMPLES, SUM_VOID, SUM_WITHIN, SUM_BOUND, SUM_SCORED, SUM_EXCEEDED, SUM_SLIPS, SUM_SQ = (
    SUM0 + ESTIMATOR_SUM_COLUMNS.index(c) for c in ESTIMATOR_SUM_COLUMNS
)

U = np.uint64
MASK32, SH32 = U(0xFFFFFFFF), U(32)
GYRO_PAIR = U(sn.GYRO_NOISE_CHANNEL // 2)
DROPOUT_PAIR = U(sn.SPEED_DROPOUT_PAIR)


# -- the maths, written once ------------------------------------------------------------------


@inlined
def maximum(a, b):
    """The larger of ``a`` and ``b`` (``a > b ? a : b``; the inputs are finite)."""
    return select(a > b, a, b)


@inlined
def minimum(a, b):
    """The smaller of ``a`` and ``b`` (``a < b ? a : b``; the inputs are finite)."""
    return select(a < b, a, b)


@inlined
def ekf_update(x0, x1, p00, p01, p10, p11, h0, h1, innovation, r, use):
    """One scalar measurement update in Joseph's form where ``use`` (elsewhere the state as it
    was): ``S = H P H^T + R``, ``K = P H^T / S``, ``x + K (y - h)``,
    ``(I - K H) P (I - K H)^T + R K K^T``, symmetrised.  Slips [-], covariances [-],
    ``H`` [m/s or rad/s per unit slip]; scalars or (runs,) arrays.

    Returns ``(x0, x1, p00, p01, p10, p11)``."""
    ph0 = p00 * h0 + p01 * h1
    ph1 = p10 * h0 + p11 * h1
    s = (h0 * ph0 + h1 * ph1) + r
    ok = use & (s > 0.0)
    den = select(ok, s, 1.0)
    k0 = select(ok, ph0 / den, 0.0)
    k1 = select(ok, ph1 / den, 0.0)
    x0 = x0 + k0 * innovation
    x1 = x1 + k1 * innovation
    a00 = 1.0 - k0 * h0
    a01 = 0.0 - k0 * h1
    a10 = 0.0 - k1 * h0
    a11 = 1.0 - k1 * h1
    b00 = a00 * p00 + a01 * p10  # A P
    b01 = a00 * p01 + a01 * p11
    b10 = a10 * p00 + a11 * p10
    b11 = a10 * p01 + a11 * p11
    n00 = (b00 * a00 + b01 * a01) + (r * k0) * k0  # A P A^T + R K K^T
    n01 = (b00 * a10 + b01 * a11) + (r * k0) * k1
    n10 = (b10 * a00 + b11 * a01) + (r * k1) * k0
    n11 = (b10 * a10 + b11 * a11) + (r * k1) * k1
    return x0, x1, 0.5 * (n00 + n00), 0.5 * (n01 + n10), 0.5 * (n10 + n01), 0.5 * (n11 + n11)


@inlined
def interval_product(alo, ahi, blo, bhi):
    """The interval product ``[alo, ahi] [blo, bhi]``: ``(lo, hi)``."""
    c0 = alo * blo
    c1 = alo * bhi
    c2 = ahi * blo
    c3 = ahi * bhi
    lo = minimum(minimum(c0, c1), minimum(c2, c3))
    hi = maximum(maximum(c0, c1), maximum(c2, c3))
    return lo, hi


@inlined
def interval_contract(
    b, eps_w, eps_g, eps_v, margin, sweeps, lo0, lo1, hi0, hi1, w0, w1, gyro, gyro_ok, speed, ok
):
    """The slip intervals after the strips of one sample (step 2 of
    :mod:`slipbench.closedloop.estimators.interval`): the wheels' ground speeds
    ``A = (1 - [lo, hi]) W`` cut by the gyro's strip ``D`` (where ``gyro_ok``) and the speed's
    ``S`` (where ``ok``), ``sweeps`` times, and back to slip where ``W`` excludes 0; an empty
    ``A`` gives the empty interval ``(inf, -inf)`` on both wheels.  Bounds b [m], eps_w
    [m/s], eps_g [rad/s], eps_v [m/s], margin [-]; scalars or (runs,) arrays.

    Returns ``(lo0, lo1, hi0, hi1)``."""
    wlo0, whi0 = w0 - eps_w, w0 + eps_w
    wlo1, whi1 = w1 - eps_w, w1 + eps_w
    ar_lo, ar_hi = interval_product(1.0 - hi0, 1.0 - lo0, wlo0, whi0)
    al_lo, al_hi = interval_product(1.0 - hi1, 1.0 - lo1, wlo1, whi1)
    d_lo = b * (gyro - eps_g) - margin
    d_hi = b * (gyro + eps_g) + margin
    s_lo = 2.0 * (speed - eps_v) - margin
    s_hi = 2.0 * (speed + eps_v) + margin
    both = gyro_ok & ok  # both strips: their crossing's bounding box
    ar_lo = select(both, maximum(ar_lo, 0.5 * (s_lo + d_lo)), ar_lo)
    ar_hi = select(both, minimum(ar_hi, 0.5 * (s_hi + d_hi)), ar_hi)
    al_lo = select(both, maximum(al_lo, 0.5 * (s_lo - d_hi)), al_lo)
    al_hi = select(both, minimum(al_hi, 0.5 * (s_hi - d_lo)), al_hi)
    for _ in range(sweeps):
        ar_lo = select(gyro_ok, maximum(ar_lo, al_lo + d_lo), ar_lo)  # a_r - a_l in D
        ar_hi = select(gyro_ok, minimum(ar_hi, al_hi + d_hi), ar_hi)
        al_lo = select(gyro_ok, maximum(al_lo, ar_lo - d_hi), al_lo)
        al_hi = select(gyro_ok, minimum(al_hi, ar_hi - d_lo), al_hi)
        ar_lo = select(ok, maximum(ar_lo, s_lo - al_hi), ar_lo)  # a_r + a_l in S
        ar_hi = select(ok, minimum(ar_hi, s_hi - al_lo), ar_hi)
        al_lo = select(ok, maximum(al_lo, s_lo - ar_hi), al_lo)
        al_hi = select(ok, minimum(al_hi, s_hi - ar_lo), al_hi)
    # back to slip, i = 1 - a / w, where W excludes 0: the quotient's extremes are at corners
    sure0 = (wlo0 > 0.0) | (whi0 < 0.0)
    sure1 = (wlo1 > 0.0) | (whi1 < 0.0)
    q_lo0, q_hi0 = interval_product(
        ar_lo, ar_hi, 1.0 / select(sure0, whi0, 1.0), 1.0 / select(sure0, wlo0, 1.0)
    )
    q_lo1, q_hi1 = interval_product(
        al_lo, al_hi, 1.0 / select(sure1, whi1, 1.0), 1.0 / select(sure1, wlo1, 1.0)
    )
    new_lo0 = select(sure0, maximum(lo0, (1.0 - q_hi0) - margin), lo0)
    new_hi0 = select(sure0, minimum(hi0, (1.0 - q_lo0) + margin), hi0)
    new_lo1 = select(sure1, maximum(lo1, (1.0 - q_hi1) - margin), lo1)
    new_hi1 = select(sure1, minimum(hi1, (1.0 - q_lo1) + margin), hi1)
    empty = (ar_lo > ar_hi) | (al_lo > al_hi)
    return (
        select(empty, np.inf, new_lo0),
        select(empty, np.inf, new_lo1),
        select(empty, -np.inf, new_hi0),
        select(empty, -np.inf, new_hi1),
    )


# -- the kernel's step ---------------------------------------------------------------------------


def none_fields(steps: int) -> dict:
    """The :class:`~slipbench.closedloop.engine.kernel.KernelScenario` fields of a loop without an
    estimator (the oracle), typed as with one (one specialisation)."""
    return {
        "estimator": NONE,
        "latency": 0,
        "sensing": np.zeros(N_SENSING),
        "sensing_counts": np.zeros((int(steps), 3), dtype=np.int64),
    }


@inlined(inline="never")
def start(plant, E, m):
    """Rows of the block's ``m`` runs before sample 0: the sensors at rest (angles 0, nothing
    delivered), the estimator's prior, the estimate and bound it serves at sample 0
    (:func:`slipbench.closedloop.estimators.sensing.start`)."""
    prm = plant.sensing
    ekf = plant.estimator == EKF
    if ekf:
        half = prm[N_SIGMA] * np.sqrt(prm[PRIOR_VAR])
        bound = np.sqrt(half * half + prm[AHEAD_WALK])
        for j in range(m):
            E[X0, j], E[X1, j] = prm[PRIOR0], prm[PRIOR1]
            E[P00, j], E[P01, j], E[P11, j] = prm[PRIOR_VAR], 0.0, prm[PRIOR_VAR]
            E[NEXT0, j], E[NEXT1, j] = prm[PRIOR0], prm[PRIOR1]
            E[BOUND0, j], E[BOUND1, j] = bound, bound
    else:
        lo, hi = prm[SLIP_LO], prm[SLIP_HI]
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        for j in range(m):
            E[LO0, j], E[LO1, j], E[HI0, j], E[HI1, j] = lo, lo, hi, hi
            E[BAD, j] = 0.0
            E[NEXT0, j], E[NEXT1, j] = mid, mid
            E[BOUND0, j], E[BOUND1, j] = half + prm[GROW], half + prm[GROW]


@inlined
def at_rest(x):
    """``x``, or 0 where it is not finite (a stopped run is measured at rest)."""
    return select(np.isfinite(x), x, 0.0)


@inlined
def kinematic_truth(E, j, c0, c1, mo0, mo1, sr, sl, bp, sc0, sc1, q, g, lags, substeps):
    """Rows RIM0, RIM1, VEL, YAW of run ``j`` on the kinematic plant: the encoders' rim speeds
    (the delivered rim speeds' mean over the sample, :func:`~slipbench.closedloop.plant.
    sample_mean` of the target (c0, c1) [m/s] from the motor (mo0, mo1) at the sample's start,
    over the radius scales), and the ground speed and yaw rate of (3) with the true slip
    (sr, sl) and the plant's wheel base bp [m]."""
    t0 = 0.0
    t1 = 0.0
    m0 = mo0
    m1 = mo1
    for _ in range(substeps):
        gap0 = m0 - c0
        gap1 = m1 - c1
        t0 = t0 + (c0 + gap0 * g)
        t1 = t1 + (c1 + gap1 * g)
        m0 = c0 + gap0 * q
        m1 = c1 + gap1 * q
    r0 = select(lags, t0 / substeps, c0)
    r1 = select(lags, t1 / substeps, c1)
    ef0 = r0 * (1.0 - sr)
    ef1 = r1 * (1.0 - sl)
    E[RIM0, j] = at_rest(r0 / sc0)
    E[RIM1, j] = at_rest(r1 / sc1)
    E[VEL, j] = at_rest(0.5 * (ef0 + ef1))
    E[YAW, j] = at_rest((ef0 - ef1) / bp)


@inlined
def traction_truth(E, j, rd0, rd1, gd0, gd1, th, T, sc0, sc1):
    """Rows RIM0, RIM1, VEL, YAW of run ``j`` on the traction plant
    (:func:`slipbench.closedloop.estimators.sensing.wheel_motion`): the sample's rim distances
    (rd0, rd1) and ground distances (gd0, gd1) [m] over T_m, the heading th [rad] at its end
    against row TH0 (its start)."""
    E[RIM0, j] = at_rest(rd0 / (T * sc0))
    E[RIM1, j] = at_rest(rd1 / (T * sc1))
    E[VEL, j] = at_rest(0.5 * (gd0 + gd1) / T)
    E[YAW, j] = at_rest((th - E[TH0, j]) / T)


@inlined
def score(E, j, est0, est1, slip0, slip1, alive, tolerance):
    """Serve the bound of sample ``k`` (row SERVED) and stream run ``j``'s sums of
    :data:`~slipbench.closedloop.traces.ESTIMATOR_SUM_COLUMNS` for it
    (:func:`slipbench.closedloop.metrics.estimator_sums`, sample by sample): the clipped
    estimate (est0, est1) against the slip (slip0, slip1) [-], delta* ``tolerance`` [-]."""
    b0 = E[BOUND0, j]
    b1 = E[BOUND1, j]
    E[SERVED0, j] = b0
    E[SERVED1, j] = b1
    present = alive & ~np.isnan(b0) & ~np.isnan(b1)
    void = present & (np.isinf(b0) | np.isinf(b1))
    finite = present & ~void
    e0 = est0 - slip0
    e1 = est1 - slip1
    slips = present & np.isfinite(e0) & np.isfinite(e1)
    scored = finite & slips
    within = finite & (b0 <= tolerance) & (b1 <= tolerance)
    exceeded = scored & ((abs(e0) > b0) | (abs(e1) > b1))
    E[SUM_SAMPLES, j] += select(present, 1.0, 0.0)
    E[SUM_VOID, j] += select(void, 1.0, 0.0)
    E[SUM_WITHIN, j] += select(within, 1.0, 0.0)
    E[SUM_BOUND, j] += select(finite, maximum(b0, b1), 0.0)
    E[SUM_SCORED, j] += select(scored, 1.0, 0.0)
    E[SUM_EXCEEDED, j] += select(exceeded, 1.0, 0.0)
    E[SUM_SLIPS, j] += select(slips, 1.0, 0.0)
    E[SUM_SQ, j] += select(slips, e0 * e0 + e1 * e1, 0.0)


@inlined(inline="never")
def advance(plant, E, HIST, PIPE, HC, m, k, i0):
    """The sensors measure sample ``k`` of the block's ``m`` runs (first run ``i0``) from rows
    RIM0 .. YAW, and the estimator steps: rows NEXT and BOUND for sample ``k + 1``
    (:func:`slipbench.closedloop.estimators.sensing.advance`)."""
    prm = plant.sensing
    counts = plant.sensing_counts
    gyro_n, speed_n, late_n = counts[k, 0], counts[k, 1], counts[k, 2]
    lat = plant.latency
    slots = lat + 1
    slot = k % slots
    back = (k + 1) % slots  # sample k - L's slot
    HC[slot] = gyro_n
    key0, key1, first = plant.key0, plant.key1, plant.first
    sample = np.uint64(k)
    t_r, res, per_count = prm[T_OVER_R], prm[RESOLUTION], prm[COUNT_SPEED]
    g_root = np.sqrt(float(max(gyro_n, 1)))
    s_root = np.sqrt(float(max(speed_n, 1)))
    g_std, g_bound, s_std, s_bound = (
        prm[GYRO_STD],
        prm[GYRO_BOUND],
        prm[SPEED_STD],
        prm[SPEED_BOUND],
    )
    fresh = gyro_n > 0
    taking = speed_n > 0
    arrived = k >= lat
    p_drop = prm[DROPOUT]
    if taking and p_drop > 0.0:  # row MV: whether the source's value is taken (not dropped)
        kept_values(plant, E, m, sample, i0, p_drop)
    else:  # no draw needed: a probability of 0 drops nothing (the uniform is below 1)
        taken = 1.0 if taking else 0.0
        for j in range(m):
            E[MV, j] = taken
    for j in range(m):  # the sensors (closedloop.sensors.sense)
        run = first + np.uint64(i0 + j)
        z_gyro, z_speed = normal_pair(key0, key1, run, sample, GYRO_PAIR)
        a0 = E[ANG0, j] + E[RIM0, j] * t_r
        a1 = E[ANG1, j] + E[RIM1, j] * t_r
        c0 = np.floor(a0 / res)
        c1 = np.floor(a1 / res)
        w0 = (c0 - E[CNT0, j]) * per_count
        w1 = (c1 - E[CNT1, j]) * per_count
        E[ANG0, j], E[ANG1, j], E[CNT0, j], E[CNT1, j] = a0, a1, c0, c1
        gy = E[YAW, j] + prm[GYRO_BIAS]
        gy = gy + clip(g_std * z_gyro / g_root, -g_bound, g_bound)
        gy = select(fresh, gy, E[GHELD, j])
        v = E[VEL, j] + clip(s_std * z_speed / s_root, -s_bound, s_bound)
        PIPE[slot, 0, j] = v
        PIPE[slot, 1, j] = E[MV, j]
        valid = (PIPE[back, 1, j] != 0.0) & arrived
        sp = select(valid, PIPE[back, 0, j], E[SHELD, j])
        E[GHELD, j], E[SHELD, j] = gy, sp
        # the estimator's history (estimators.history.push) and this sample's measurements
        HIST[slot, 0, j], HIST[slot, 1, j], HIST[slot, 2, j] = w0, w1, gy
        E[MW0, j], E[MW1, j], E[MG, j], E[MS, j] = w0, w1, gy, sp
        E[MV, j] = select(valid, 1.0, 0.0)
    if plant.estimator == EKF:
        ekf_step(prm, E, HIST, m, gyro_n, late_n, back, lat)
    else:
        interval_step(prm, E, m, gyro_n, late_n, lat)
        if lat > 0:  # the late speed
            interval_late(prm, E, HIST, HC, m, late_n, back)
        interval_serve(prm, E, m)


@inlined(inline="never")
def kept_values(plant, E, m, sample, i0, p_drop):
    """Row MV of the block's runs: 1 where the speed source's value of sample ``sample`` is
    not dropped (its counter-based uniform, pair ``SPEED_DROPOUT_PAIR``, is not below
    ``p_drop``), else 0 (a function of its own: numba's inlining mislays the generator's
    variables in a branch)."""
    key0, key1, first = plant.key0, plant.key1, plant.first
    for j in range(m):
        run = first + np.uint64(i0 + j)
        x0, x1, _, _ = philox4x32(sample, run & MASK32, run >> SH32, DROPOUT_PAIR, key0, key1)
        E[MV, j] = select(uniform_pair(x0, x1) - 1.0 < p_drop, 0.0, 1.0)


@inlined
def ekf_step(prm, E, HIST, m, gyro_n, late_n, back, lat):
    """The EKF's step (:func:`slipbench.closedloop.estimators.ekf.step`) for the block's runs,
    on the measurements :func:`advance` left in rows MW0, MW1 (encoders), MG (gyro), MS (speed)
    and MV (its validity)."""
    b = prm[WHEEL_BASE]
    walk, var_w = prm[WALK], prm[VAR_W]
    gyro_r = prm[GYRO_VAR] / gyro_n if gyro_n > 0 else 0.0
    speed_r = prm[SPEED_VAR] / late_n if late_n > 0 else 0.0
    bb = b * b
    speed_on = late_n > 0
    for j in range(m):
        x0, x1 = E[X0, j], E[X1, j]
        p00, p01, p11 = E[P00, j] + walk, E[P01, j], E[P11, j] + walk
        p10 = p01
        if gyro_n > 0:
            w0, w1 = E[MW0, j], E[MW1, j]
            g0 = 1.0 - x0
            g1 = 1.0 - x1
            h = (g0 * w0 - g1 * w1) / b
            r = gyro_r + var_w * (g0 * g0 + g1 * g1) / bb
            y = E[MG, j] - prm[EKF_BIAS]
            x0, x1, p00, p01, p10, p11 = ekf_update(
                x0, x1, p00, p01, p10, p11, -w0 / b, w1 / b, y - h, r, True
            )
        if speed_on:
            wd0, wd1 = HIST[back, 0, j], HIST[back, 1, j]
            g0 = 1.0 - x0
            g1 = 1.0 - x1
            h = 0.5 * (g0 * wd0 + g1 * wd1)
            h0 = -0.5 * wd0
            h1 = -0.5 * wd1
            r = (speed_r + (0.25 * var_w) * (g0 * g0 + g1 * g1)) + prm[LATE_WALK] * (
                h0 * h0 + h1 * h1
            )
            x0, x1, p00, p01, p10, p11 = ekf_update(
                x0, x1, p00, p01, p10, p11, h0, h1, E[MS, j] - h, r, E[MV, j] != 0.0
            )
        E[X0, j], E[X1, j], E[P00, j], E[P01, j], E[P11, j] = x0, x1, p00, p01, p11
        half0 = prm[N_SIGMA] * np.sqrt(maximum(p00, 0.0))
        half1 = prm[N_SIGMA] * np.sqrt(maximum(p11, 0.0))
        E[NEXT0, j], E[NEXT1, j] = x0, x1
        E[BOUND0, j] = np.sqrt(half0 * half0 + prm[AHEAD_WALK])
        E[BOUND1, j] = np.sqrt(half1 * half1 + prm[AHEAD_WALK])


@inlined
def unless_empty(E, j, lo0, lo1, hi0, hi1, n_lo0, n_lo1, n_hi0, n_hi1):
    """Run ``j``'s interval (rows LO, HI): the new one unless it is empty, else the old one,
    and row BAD set where it was (:func:`slipbench.closedloop.estimators.interval.step`'s
    ``_unless_empty``)."""
    bad = (n_lo0 > n_hi0) | (n_lo1 > n_hi1)
    E[LO0, j] = select(bad, lo0, n_lo0)
    E[LO1, j] = select(bad, lo1, n_lo1)
    E[HI0, j] = select(bad, hi0, n_hi0)
    E[HI1, j] = select(bad, hi1, n_hi1)
    E[BAD, j] = select(bad | (E[BAD, j] != 0.0), 1.0, 0.0)


@inlined
def interval_step(prm, E, m, gyro_n, late_n, lat):
    """The interval's step (:func:`slipbench.closedloop.estimators.interval.step`) for the
    block's runs up to the late speed: predict, contract with the sample's measurements (the
    rows :func:`advance` left, see :func:`ekf_step`), keep the prediction where that is
    empty (row BAD: contradicted so far)."""
    b, eps_w, eps_g, eps_v = prm[WHEEL_BASE], prm[EPS_W], prm[EPS_G], prm[EPS_V]
    grow, i_lo, i_hi, margin = prm[GROW], prm[SLIP_LO], prm[SLIP_HI], prm[MARGIN]
    sweeps = int(prm[SWEEPS])
    fresh = gyro_n > 0
    now = (lat == 0) & (late_n > 0)  # the speed of this very sample
    for j in range(m):
        lo0 = maximum(E[LO0, j] - grow, i_lo)
        lo1 = maximum(E[LO1, j] - grow, i_lo)
        hi0 = minimum(E[HI0, j] + grow, i_hi)
        hi1 = minimum(E[HI1, j] + grow, i_hi)
        speed_ok = (E[MV, j] != 0.0) & now
        n_lo0, n_lo1, n_hi0, n_hi1 = interval_contract(
            b, eps_w, eps_g, eps_v, margin, sweeps, lo0, lo1, hi0, hi1,
            E[MW0, j], E[MW1, j], E[MG, j], fresh, E[MS, j], speed_ok,
        )  # fmt: skip
        unless_empty(E, j, lo0, lo1, hi0, hi1, n_lo0, n_lo1, n_hi0, n_hi1)


@inlined
def interval_late(prm, E, HIST, HC, m, late_n, back):
    """The interval's late speed (latency L > 0): the speed of sample ``k - L`` contracts the
    interval of that sample's slip, within ``d = rho L T_m`` of today's, with the encoders and
    gyro of that sample (the history's slot ``back``)."""
    b, eps_w, eps_g, eps_v = prm[WHEEL_BASE], prm[EPS_W], prm[EPS_G], prm[EPS_V]
    d, i_lo, i_hi, margin = prm[LATE_GROW], prm[SLIP_LO], prm[SLIP_HI], prm[MARGIN]
    sweeps = int(prm[SWEEPS])
    then_fresh = HC[back] > 0
    has_speed = late_n > 0
    for j in range(m):
        lo0, lo1, hi0, hi1 = E[LO0, j], E[LO1, j], E[HI0, j], E[HI1, j]
        then = (E[MV, j] != 0.0) & has_speed
        t_lo0, t_lo1, t_hi0, t_hi1 = interval_contract(
            b, eps_w, eps_g, eps_v, margin, sweeps,
            maximum(lo0 - d, i_lo), maximum(lo1 - d, i_lo),
            minimum(hi0 + d, i_hi), minimum(hi1 + d, i_hi),
            HIST[back, 0, j], HIST[back, 1, j], HIST[back, 2, j], then_fresh, E[MS, j], then,
        )  # fmt: skip
        n_lo0 = select(then, maximum(lo0, t_lo0 - d), lo0)
        n_lo1 = select(then, maximum(lo1, t_lo1 - d), lo1)
        n_hi0 = select(then, minimum(hi0, t_hi0 + d), hi0)
        n_hi1 = select(then, minimum(hi1, t_hi1 + d), hi1)
        unless_empty(E, j, lo0, lo1, hi0, hi1, n_lo0, n_lo1, n_hi0, n_hi1)


@inlined
def interval_serve(prm, E, m):
    """The interval's estimate (its midpoint) and bound (its half-width plus ``rho T_m``;
    ``inf`` once contradicted, :func:`slipbench.closedloop.estimators.sensing.ahead`) for
    the next sample."""
    grow = prm[GROW]
    for j in range(m):
        lo0, lo1, hi0, hi1 = E[LO0, j], E[LO1, j], E[HI0, j], E[HI1, j]
        broken = E[BAD, j] != 0.0
        E[NEXT0, j] = 0.5 * (lo0 + hi0)
        E[NEXT1, j] = 0.5 * (lo1 + hi1)
        E[BOUND0, j] = select(broken, np.inf, 0.5 * (hi0 - lo0) + grow)
        E[BOUND1, j] = select(broken, np.inf, 0.5 * (hi1 - lo1) + grow)


def sensing_counts(sensors: sn.Sensors, steps: int) -> NDArray:
    """(steps, 3) int64: per sample ``k`` the gyro's samples in it, the speed source's, and the
    speed source's in sample ``k - L`` (0 for ``k < L``): the counts
    :func:`~slipbench.closedloop.sensors.sense` computes, the same for every run."""
    T, src, L = sensors.sample_time, sensors.speed_source, sensors.speed_source.latency
    out = np.zeros((int(steps), 3), dtype=np.int64)
    for k in range(int(steps)):
        out[k, 0] = sn.samples_in(k, sensors.gyro.rate, T)
        out[k, 1] = sn.samples_in(k, src.rate, T)
        out[k, 2] = sn.samples_in(k - L, src.rate, T) if k >= L else 0
    return out


def sensor_constants(sensors: sn.Sensors, wheel_base: float) -> NDArray:
    """:data:`N_SENSING` floats with the sensors' constants filled in (module rows)."""
    enc, gyro, src, T = sensors.encoders, sensors.gyro, sensors.speed_source, sensors.sample_time
    out = np.zeros(N_SENSING)
    out[T_OVER_R] = T / enc.wheel_radius
    out[RESOLUTION] = enc.resolution
    out[COUNT_SPEED] = enc.resolution * enc.wheel_radius / T
    out[GYRO_BIAS], out[GYRO_STD], out[GYRO_BOUND] = gyro.bias, gyro.noise_std, gyro.noise_bound
    out[SPEED_STD], out[SPEED_BOUND] = src.noise_std, src.noise_bound
    out[DROPOUT] = src.dropout
    out[WHEEL_BASE] = float(wheel_base)
    return out


def ekf_constants(params, sensors: sn.Sensors) -> NDArray:
    """The constants of an :class:`~slipbench.closedloop.estimators.ekf.EkfParams` (with the
    sensors'), each as :func:`~slipbench.closedloop.estimators.ekf.step` computes it."""
    out = sensor_constants(sensors, params.wheel_base)
    T = params.sample_time
    walk = params.slip_rate_std**2 * T
    out[WALK] = walk
    out[VAR_W] = params.encoder_speed_std**2
    out[GYRO_VAR] = params.gyro_std**2
    out[SPEED_VAR] = params.speed_std**2
    out[LATE_WALK] = params.latency * walk
    out[N_SIGMA] = params.n_sigma
    out[AHEAD_WALK] = (params.n_sigma * params.slip_rate_std) ** 2 * T
    out[EKF_BIAS] = params.gyro_bias
    out[PRIOR0], out[PRIOR1] = (float(v) for v in params.initial_slip)
    out[PRIOR_VAR] = params.initial_std**2
    return out


def interval_constants(params, sensors: sn.Sensors) -> NDArray:
    """The constants of an :class:`~slipbench.closedloop.estimators.interval.IntervalParams`
    (with the sensors'), each as :func:`~slipbench.closedloop.estimators.interval.step`
    computes it."""
    out = sensor_constants(sensors, params.wheel_base)
    grow = params.slip_rate * params.sample_time
    out[EPS_W], out[EPS_G], out[EPS_V] = params.encoder_error, params.gyro_error, params.speed_error
    out[GROW] = grow
    out[LATE_GROW] = grow * params.latency
    out[SLIP_LO], out[SLIP_HI] = (float(v) for v in params.slip_range)
    out[MARGIN] = params.margin
    out[SWEEPS] = float(params.sweeps)
    return out


def check_latency(params, sensors: sn.Sensors) -> int:
    """The latency L [samples] both the estimator and the sensors assume (they must agree)."""
    latency = int(sensors.speed_source.latency)
    if int(params.latency) != latency:
        msg = (
            f"estimator latency {params.latency} differs from the speed source's {latency}: "
            "the kernel keeps one history"
        )
        raise ValueError(msg)
    return latency
