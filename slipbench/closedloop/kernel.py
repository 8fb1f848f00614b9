"""The compiled closed loop: one numba kernel for every controller, run-parallel.

The numpy loop of :func:`slipbench.closedloop.simulate.simulate` is the reference; this kernel
does the same arithmetic in the same order for one run at a time (``prange`` over blocks of
runs, each block owned by one thread), so its traces agree with the reference to round-off and
are bit-identical whatever the number of threads.  ``fastmath`` is off: NaN and infinity
handling is kept.

The entry is ``kernel(law, plant, spec, keep, out)``, each a named tuple of arrays:
:class:`~slipbench.closedloop.kernel_law.KernelLaw` (the controller, from its
``kernel_law()``), :class:`Plant` (the scenario), :class:`~slipbench.closedloop.traces.MetricSpec`
(what the streamed sums need, and the divergence limit) and :class:`Outputs`.  Inside the
parallel loop the tuples are only handed to :func:`run_block`: numba loses writes through a
tuple's array attribute in a ``prange`` body.

Compiled code is cached on disk (``NUMBA_CACHE_DIR``, by default a ``slipbench/numba``
directory in the user's cache, so a read-only install works).  The kernel compiles
:func:`~slipbench.closedloop.traces.within_limit` and reads :data:`KIND` and
:data:`~slipbench.closedloop.traces.SUM_COLUMNS` as constants; numba's cache checks this
file only, so clear the cache after changing those.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.counter_rng import seed_key
from slipbench.closedloop.kernel_law import KIND, KernelLaw
from slipbench.closedloop.traces import N_SUMS, MetricSpec, sum_index, within_limit

__all__ = ["Outputs", "Plant", "lp_weights_batch", "run_kernel"]


# kernel_math sets NUMBA_CACHE_DIR before it imports numba
from slipbench.closedloop.kernel_math import normal_pair  # noqa: I001 (first: the cache directory)
from numba import njit, prange, typeof

TWO_PI = 2.0 * np.pi
PI = np.pi
#: Runs per block: one thread advances a block through time, so its trace writes stay close.
BLOCK = 64

# kind codes (compile-time constants of the kernel)
CANUDAS = KIND["canudas"]
CANUDAS_NONLINEAR = KIND["canudas_nonlinear"]
SLIP_COMPENSATED = KIND["slip_compensated"]
ADAPTIVE = KIND["adaptive"]
LTV_UNICYCLE = KIND["ltv_unicycle"]
LTV_SLIP_COMPENSATED = KIND["ltv_slip_compensated"]

# columns of the streamed sums (each *_e_x the first of a triple)
SQ = sum_index("sq_e_x")
MAX_ABS = sum_index("max_abs_e_x")
ABS_E_Y = sum_index("abs_e_y")
VALID = sum_index("valid")
LAST = sum_index("last_e_x")
INSIDE = sum_index("inside")
VIOLATING = sum_index("violating")
CMD_VALID = sum_index("cmd_valid")
SATURATED = sum_index("saturated")
WHEEL_TV = sum_index("wheel_tv")
VIRTUAL_TV = sum_index("virtual_tv")
SLIP_ERROR = sum_index("max_abs_slip_error")
STARTED_INSIDE = sum_index("started_inside")
LEFT_ELLIPSOID = sum_index("left_ellipsoid")


class Plant(NamedTuple):
    """The scenario as the kernel sees it.

    ``ref_poses`` (N + 1, 3), ``ref_wheels`` (N, 2), ``slip`` (N, n or 1, 2) true slip (one
    column: the same for every run), ``z`` (n, N, 7) noise, run-major, when ``counter`` is
    False; with ``counter`` the kernel computes it (``z`` is then empty): run ``i`` is run
    ``first + i`` of the Philox key (``key0``, ``key1``) of
    :mod:`~slipbench.closedloop.counter_rng`; ``runs`` n; ``pose0`` (3,),
    ``noise_std`` (4,) = (position, position, heading, slip); the slip box, v^M, b, T_m and
    the bound of the slip estimate error (``inf``: unbounded).  ``wheel_base`` is the design's
    (the laws believe it); the imperfections of :class:`~slipbench.closedloop.plant.PlantModel`
    follow: the delay d [samples], the ramp a T_m per sample (``inf``: none), the lag's
    sub-step constants (q, g) of :meth:`~slipbench.closedloop.plant.PlantModel.lag` and whether
    it lags, the sub-steps S, the plant's wheel base and the radius scales (2,), and the rim
    speeds at t_0 (2,).
    """

    ref_poses: NDArray
    ref_wheels: NDArray
    slip: NDArray
    z: NDArray
    runs: int
    counter: bool
    key0: np.uint64
    key1: np.uint64
    first: np.uint64
    pose0: NDArray
    noise_std: NDArray
    slip_lo: float
    slip_hi: float
    max_wheel_speed: float
    wheel_base: float
    sample_time: float
    slip_error_bound: float
    input_delay: int
    ramp: float
    lag_decay: float
    lag_gain: float
    lags: bool
    substeps: int
    plant_wheel_base: float
    wheel_scale: NDArray
    motor0: NDArray


class Outputs(NamedTuple):
    """What the kernel writes: time-major traces of the runs ``i < keep`` (as in
    :class:`~slipbench.closedloop.traces.Traces`), and for every run the streamed ``sums``
    (n, N_SUMS), the ``clipped`` slip estimates and ``diverged_at``."""

    pose: NDArray
    e_true: NDArray
    e_meas: NDArray
    slip_est: NDArray
    u: NDArray
    cmd: NDArray
    wheels: NDArray
    motor: NDArray
    sums: NDArray
    clipped: NDArray
    diverged_at: NDArray


inside_limit = njit(cache=True, inline="always")(within_limit)


@njit(cache=True, inline="always")
def sinc(x):  # numpy's: sin(pi x) / (pi x), with x = 0 replaced by 1e-20
    y = PI * (x if x != 0.0 else 1.0e-20)
    return np.sin(y) / y


@njit(cache=True, inline="always")
def clip(x, lo, hi):  # np.clip: NaN stays NaN
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


@njit(cache=True, inline="always")
def err(xr, yr, thr, x, y, th, out):
    dx = xr - x
    dy = yr - y
    c = np.cos(th)
    s = np.sin(th)
    dth = thr - th
    dth = dth - TWO_PI * np.round(dth / TWO_PI)
    out[0] = c * dx + s * dy
    out[1] = -s * dx + c * dy
    out[2] = dth


@njit(cache=True, inline="always")
def triangle_weights(px, py, origin, inverse, simplices, out, at):
    # lambda of (42) at the LP point (px, py): barycentric weights in the first triangle of the
    # hull's fan that holds it (scheduling.exact_lp_weights_at), written to out[at + j]; all NaN
    # outside the hull.  out[at:at + n] must be zero on entry.
    for tt in range(simplices.shape[0]):
        rx = px - origin[tt, 0]
        ry = py - origin[tt, 1]
        l1 = inverse[tt, 0, 0] * rx + inverse[tt, 0, 1] * ry
        l2 = inverse[tt, 1, 0] * rx + inverse[tt, 1, 1] * ry
        l0 = 1.0 - l1 - l2
        if l0 >= -1e-12 and l1 >= -1e-12 and l2 >= -1e-12:
            l0 = max(l0, 0.0)
            l1 = max(l1, 0.0)
            l2 = max(l2, 0.0)
            tot = l0 + l1 + l2
            out[at + simplices[tt, 0]] = l0 / tot
            out[at + simplices[tt, 1]] = l1 / tot
            out[at + simplices[tt, 2]] = l2 / tot
            return
    for j in range(16):
        out[at + j] = np.nan


@njit(cache=True)
def lp_weights_batch(points, origin, inverse, simplices, out):
    """lambda of (42) for each LP point (m, 2) into out (m, 16): the kernel's construction,
    batched (the compiled twin of scheduling.exact_lp_weights_at, for 16 vertices)."""
    flat = out.reshape(-1)
    flat[:] = 0.0
    for r in range(points.shape[0]):
        triangle_weights(points[r, 0], points[r, 1], origin, inverse, simplices, flat, 16 * r)


@njit(cache=True, inline="always")
def body_command(v, omega, compensate, b, r0, r1, s0, s1, out):
    # wheels from (v, omega), divided by (1 - i_est) when compensating ([13]); the virtual
    # inputs (8)(9): body velocity of the reference minus that of the command
    half = 0.5 * b * omega
    wr = v + half
    wl = v - half
    if compensate:
        wr = wr / (1.0 - s0)
        wl = wl / (1.0 - s1)
    ew0 = wr * (1.0 - s0)
    ew1 = wl * (1.0 - s1)
    out[0] = wr
    out[1] = wl
    out[2] = 0.5 * (r0 + r1) - 0.5 * (ew0 + ew1)
    out[3] = (r0 - r1) / b - (ew0 - ew1) / b


@njit(cache=True, inline="always")
def command(law, b, e, r0, r1, s0, s1, out, work):
    # out = (wheel_r, wheel_l, u1, u2) of the law for the error e, reference wheel speeds
    # (r0, r1) and slip estimates (s0, s1)
    kind = law.kind
    if kind in (LTV_UNICYCLE, LTV_SLIP_COMPENSATED):
        # K(v_ref) from the cubic spline, as scipy's PPoly evaluates it
        knots = law.knots
        coef = law.coef
        v_ref = 0.5 * (r0 + r1)
        w_ref = (r0 - r1) / b
        m = knots.shape[0]
        i = 0
        j = m - 1
        while j - i > 1:  # the last knot <= v_ref (clamped to the first and the last interval)
            mid = (i + j) // 2
            if knots[mid] <= v_ref:
                i = mid
            else:
                j = mid
        dx = v_ref - knots[i]
        for c in range(6):
            acc = 0.0
            for p in range(4):
                acc = acc * dx + coef[p, i, c]
            work[24 + c] = acc
        v = v_ref + (work[24] * e[0] + work[25] * e[1] + work[26] * e[2])
        omega = w_ref + (work[27] * e[0] + work[28] * e[1] + work[29] * e[2])
        body_command(v, omega, kind == LTV_SLIP_COMPENSATED, b, r0, r1, s0, s1, out)
        return
    if kind in (CANUDAS, CANUDAS_NONLINEAR, SLIP_COMPENSATED):
        zeta, beta = law.scalars[0], law.scalars[1]
        v_ref = 0.5 * (r0 + r1)
        w_ref = (r0 - r1) / b
        k13 = 2.0 * zeta * np.sqrt(w_ref**2 + beta * v_ref**2)
        lateral = e[1] * sinc(e[2] / PI) if kind == CANUDAS_NONLINEAR else e[1]
        v = v_ref * np.cos(e[2]) + k13 * e[0]
        omega = w_ref + beta * v_ref * lateral + k13 * e[2]
        body_command(v, omega, kind == SLIP_COMPENSATED, b, r0, r1, s0, s1, out)
        return
    # adaptive (multilinear weights) or adaptive_lp (the LP's triangulation).  Scratch of the
    # caller, indexed (no views: a slice would cost a reference count per step): work[0:4]
    # gamma, [4:20] vertex weights, [20:24] multilinear t, [24:30] K(gamma)
    lo = law.lo
    hi = law.hi
    flat = law.flat
    work[0] = r0
    work[1] = r1
    work[2] = s0
    work[3] = s1
    for j in range(16):
        work[4 + j] = 0.0
    if kind == ADAPTIVE:
        for k in range(4):
            width = hi[k] - lo[k]
            if width > 0:
                tk = (work[k] - lo[k]) / width
                work[20 + k] = clip(tk, 0.0, 1.0)
            else:
                work[20 + k] = 0.0
        work[4] = 1.0 - work[20]
        work[5] = work[20]
        n = 2
        for k in range(1, 4):
            for i in range(n - 1, -1, -1):
                work[4 + 2 * i + 1] = work[4 + i] * work[20 + k]
                work[4 + 2 * i] = work[4 + i] * (1.0 - work[20 + k])
            n *= 2
    else:
        T = law.scalars[2]
        paper = law.scalars[3] == 0.0  # alpha_r of the paper, else the Jacobian's omega_ref
        a = (r0 * (1.0 - s0) - r1 * (1.0 - s1)) / b if paper else (r0 - r1) / b
        px = T * a
        py = T * 0.5 * (r0 + r1)
        triangle_weights(px, py, law.origin, law.inverse, law.simplices, work, 4)
    for c in range(6):
        acc = 0.0
        for j in range(16):
            acc += work[4 + j] * flat[j, c]
        work[24 + c] = acc
    u0 = work[24] * e[0] + work[25] * e[1] + work[26] * e[2]
    u1 = work[27] * e[0] + work[28] * e[1] + work[29] * e[2]
    half = 0.5 * b * u1
    out[0] = (r0 - u0 - half) / (1.0 - s0)
    out[1] = (-r1 + u0 - half) / (-1.0 + s1)
    out[2] = u0
    out[3] = u1


@njit(cache=True, inline="always")
def watch(e, spec, sums, i, k, N):
    # streams sample k of a run's true error into its sums (see traces.SUM_COLUMNS)
    P = spec.P
    emax = spec.error_max
    finite = True
    for c in range(3):
        if np.isnan(e[c]):
            finite = False
        else:
            sums[i, SQ + c] += e[c] * e[c]
            if not np.isfinite(e[c]):
                finite = False
    if k < N and not np.isnan(e[1]):
        sums[i, ABS_E_Y] += abs(e[1])
    if k == 0 or finite:
        for c in range(3):
            sums[i, LAST + c] = e[c]
    if not finite:  # only the sample that stops a run can be non-finite: it left E(P)
        if k > 0 and sums[i, STARTED_INSIDE] > 0.0:
            sums[i, LEFT_ELLIPSOID] = 1.0
        return
    sums[i, VALID] += 1.0
    level = 0.0
    out = False
    for c in range(3):
        a = abs(e[c])
        if a > sums[i, MAX_ABS + c]:
            sums[i, MAX_ABS + c] = a
        if a > emax[c]:
            out = True
        for d in range(3):
            level += e[c] * P[c, d] * e[d]
    if level <= 1.0:
        sums[i, INSIDE] += 1.0
        if k == 0:
            sums[i, STARTED_INSIDE] = 1.0
    elif k > 0 and sums[i, STARTED_INSIDE] > 0.0:
        sums[i, LEFT_ELLIPSOID] = 1.0
    if out:
        sums[i, VIOLATING] += 1.0


@njit(cache=True, inline="always")
def tv(sums, i, col, prev, now):
    d = abs(now - prev)
    if not np.isnan(d):
        sums[i, col] += d


@njit(cache=True)
def run_block(law, plant, spec, keep, out, blk):
    """Advance the runs of block ``blk`` (runs ``BLOCK blk ..``) through every step."""
    ref_poses = plant.ref_poses
    ref_wheels = plant.ref_wheels
    slip = plant.slip
    z = plant.z
    pose0 = plant.pose0
    std = plant.noise_std
    slip_lo, slip_hi = plant.slip_lo, plant.slip_hi
    vmax, b, dt = plant.max_wheel_speed, plant.wheel_base, plant.sample_time
    bound = plant.slip_error_bound
    limit = spec.divergence_limit
    v_sat = spec.max_wheel_speed
    pose, e_true, e_meas, slip_est = out.pose, out.e_true, out.e_meas, out.slip_est
    u, cmd, wheels, motor, sums = out.u, out.cmd, out.wheels, out.motor, out.sums
    delay, ramp, substeps = plant.input_delay, plant.ramp, plant.substeps
    ramps = ramp < np.inf
    lags, q, g = plant.lags, plant.lag_decay, plant.lag_gain
    bp, scale, motor0 = plant.plant_wheel_base, plant.wheel_scale, plant.motor0
    h = dt / substeps
    # z is run-major (n, N, 7); the traces are time-major and hold the runs i < keep only
    N = ref_wheels.shape[0]
    n = plant.runs
    counter, key0, key1, first = plant.counter, plant.key0, plant.key1, plant.first
    per_run = 1 if slip.shape[1] > 1 else 0  # 0: one deterministic slip for all runs
    i0 = blk * BLOCK
    m = min(n, i0 + BLOCK) - i0
    X = np.empty(m)
    Y = np.empty(m)
    TH = np.empty(m)
    PREV = np.empty((m, 4))
    APPLIED = np.empty((m, 2))  # the applied speeds of the previous sample (the ramp's start)
    MOTOR = np.empty((m, 2))  # the delivered rim speeds (the lag's state)
    BUF = np.empty((m, max(delay, 1), 2))  # the last d commands, slot k % d: the delay line
    DEAD = np.empty(m, dtype=np.int64)
    COUNT = np.zeros(m, dtype=np.int64)
    e = np.empty(3)
    o = np.empty(4)
    work = np.empty(30)
    for j in range(m):
        i = i0 + j
        X[j], Y[j], TH[j] = pose0[0], pose0[1], pose0[2]
        err(ref_poses[0, 0], ref_poses[0, 1], ref_poses[0, 2], X[j], Y[j], TH[j], e)
        if i < keep:
            for c in range(3):
                pose[0, i, c] = pose0[c]
                e_true[0, i, c] = e[c]
        watch(e, spec, sums, i, 0, N)
        for c in range(2):
            APPLIED[j, c] = clip(ref_wheels[0, c], 0.0, vmax)
            MOTOR[j, c] = motor0[c]
        DEAD[j] = N + 1
        if not inside_limit(e[0], e[1], e[2], limit):
            DEAD[j] = 0
    for k in range(N):
        for j in range(m):
            i = i0 + j
            kept = i < keep
            if DEAD[j] <= k:
                if kept:
                    for c in range(3):
                        e_meas[k, i, c] = np.nan
                        pose[k + 1, i, c] = np.nan
                        e_true[k + 1, i, c] = np.nan
                    for c in range(2):
                        slip_est[k, i, c] = np.nan
                        u[k, i, c] = np.nan
                        cmd[k, i, c] = np.nan
                        wheels[k, i, c] = np.nan
                        motor[k, i, c] = np.nan
                continue
            x, y, th = X[j], Y[j], TH[j]
            si = i * per_run
            sr = slip[k, si, 0]
            sl = slip[k, si, 1]
            if counter:
                run = first + np.uint64(i)
                z0, z1 = normal_pair(key0, key1, run, np.uint64(k), np.uint64(0))
                z2, z3 = normal_pair(key0, key1, run, np.uint64(k), np.uint64(1))
                z4, _ = normal_pair(key0, key1, run, np.uint64(k), np.uint64(2))
            else:
                z0, z1, z2, z3, z4 = z[i, k, 0], z[i, k, 1], z[i, k, 2], z[i, k, 3], z[i, k, 4]
            err(
                ref_poses[k, 0],
                ref_poses[k, 1],
                ref_poses[k, 2],
                x + std[0] * z0,
                y + std[1] * z1,
                th + std[2] * z2,
                e,
            )
            raw0 = sr + clip(std[3] * z3, -bound, bound)
            raw1 = sl + clip(std[3] * z4, -bound, bound)
            est0 = clip(raw0, slip_lo, slip_hi)
            est1 = clip(raw1, slip_lo, slip_hi)
            if est0 != raw0:
                COUNT[j] += 1
            if est1 != raw1:
                COUNT[j] += 1
            d = abs(est0 - sr)  # NaN compares false: skipped, as the reference's nanmax
            if d > sums[i, SLIP_ERROR]:
                sums[i, SLIP_ERROR] = d
            d = abs(est1 - sl)
            if d > sums[i, SLIP_ERROR]:
                sums[i, SLIP_ERROR] = d
            command(law, b, e, ref_wheels[k, 0], ref_wheels[k, 1], est0, est1, o, work)
            # the plant (closedloop.plant): delay, ramp, saturation, radius scale, lag, (3)
            w0 = o[0]
            w1 = o[1]
            if delay > 0:
                slot = k % delay
                if k >= delay:
                    w0 = BUF[j, slot, 0]
                    w1 = BUF[j, slot, 1]
                else:
                    w0 = ref_wheels[k, 0]
                    w1 = ref_wheels[k, 1]
                BUF[j, slot, 0] = o[0]
                BUF[j, slot, 1] = o[1]
            if ramps:
                w0 = clip(w0, APPLIED[j, 0] - ramp, APPLIED[j, 0] + ramp)
                w1 = clip(w1, APPLIED[j, 1] - ramp, APPLIED[j, 1] + ramp)
            a0 = clip(w0, 0.0, vmax)
            a1 = clip(w1, 0.0, vmax)
            APPLIED[j, 0] = a0
            APPLIED[j, 1] = a1
            c0 = a0 * scale[0]
            c1 = a1 * scale[1]
            m0 = c0
            m1 = c1
            if substeps == 1 and not lags:  # zoh_step with the true slip: one exact arc
                ef0 = c0 * (1.0 - sr)
                ef1 = c1 * (1.0 - sl)
                v = 0.5 * (ef0 + ef1)
                omega = (ef0 - ef1) / bp
                half = 0.5 * omega * dt
                chord = v * dt * sinc(half / PI)
                heading = th + half
                x = x + chord * np.cos(heading)
                y = y + chord * np.sin(heading)
                th = th + 2.0 * half
            else:  # plant.advance: S exact arcs of the sub-steps' mean rim speeds
                m0 = MOTOR[j, 0]
                m1 = MOTOR[j, 1]
                for _ in range(substeps):
                    if lags:
                        gap0 = m0 - c0
                        gap1 = m1 - c1
                        mean0 = c0 + gap0 * g
                        mean1 = c1 + gap1 * g
                        m0 = c0 + gap0 * q
                        m1 = c1 + gap1 * q
                    else:
                        mean0 = c0
                        mean1 = c1
                        m0 = c0
                        m1 = c1
                    ef0 = mean0 * (1.0 - sr)
                    ef1 = mean1 * (1.0 - sl)
                    v = 0.5 * (ef0 + ef1)
                    omega = (ef0 - ef1) / bp
                    half = 0.5 * omega * h
                    chord = v * h * sinc(half / PI)
                    heading = th + half
                    x = x + chord * np.cos(heading)
                    y = y + chord * np.sin(heading)
                    th = th + 2.0 * half
            MOTOR[j, 0] = m0
            MOTOR[j, 1] = m1
            X[j], Y[j], TH[j] = x, y, th
            if np.isfinite(o[0]) and np.isfinite(o[1]):
                sums[i, CMD_VALID] += 1.0
            for c in range(2):
                if o[c] < 0.0 or o[c] > v_sat:
                    sums[i, SATURATED] += 1.0
            if k > 0:
                tv(sums, i, WHEEL_TV, PREV[j, 0], a0)
                tv(sums, i, WHEEL_TV, PREV[j, 1], a1)
                tv(sums, i, VIRTUAL_TV, PREV[j, 2], o[2])
                tv(sums, i, VIRTUAL_TV, PREV[j, 3], o[3])
            PREV[j, 0] = a0
            PREV[j, 1] = a1
            PREV[j, 2] = o[2]
            PREV[j, 3] = o[3]
            if kept:
                for c in range(3):
                    e_meas[k, i, c] = e[c]
                slip_est[k, i, 0] = est0
                slip_est[k, i, 1] = est1
                u[k, i, 0] = o[2]
                u[k, i, 1] = o[3]
                cmd[k, i, 0] = o[0]
                cmd[k, i, 1] = o[1]
                wheels[k, i, 0] = a0
                wheels[k, i, 1] = a1
                motor[k, i, 0] = m0
                motor[k, i, 1] = m1
                pose[k + 1, i, 0] = x
                pose[k + 1, i, 1] = y
                pose[k + 1, i, 2] = th
            err(ref_poses[k + 1, 0], ref_poses[k + 1, 1], ref_poses[k + 1, 2], x, y, th, e)
            if kept:
                e_true[k + 1, i, 0] = e[0]
                e_true[k + 1, i, 1] = e[1]
                e_true[k + 1, i, 2] = e[2]
            watch(e, spec, sums, i, k + 1, N)
            if not inside_limit(e[0], e[1], e[2], limit):
                DEAD[j] = k + 1
    clipped, diverged_at = out.clipped, out.diverged_at
    for j in range(m):
        clipped[i0 + j] = COUNT[j]
        diverged_at[i0 + j] = DEAD[j]


@njit(cache=True, parallel=True)
def kernel(law, plant, spec, keep, out):
    """Every run of ``plant`` under ``law``: blocks of :data:`BLOCK` runs in parallel."""
    n_blocks = (plant.runs + BLOCK - 1) // BLOCK
    for blk in prange(n_blocks):  # each thread owns blocks of runs: contiguous trace writes
        run_block(law, plant, spec, keep, out, blk)


def _outputs(steps: int, runs: int, keep: int) -> Outputs:
    N, n = steps, runs
    sums = np.zeros((n, N_SUMS))
    sums[:, MAX_ABS : MAX_ABS + 3] = -np.inf
    sums[:, SLIP_ERROR] = -np.inf
    return Outputs(
        pose=np.empty((N + 1, keep, 3)),
        e_true=np.empty((N + 1, keep, 3)),
        e_meas=np.empty((N, keep, 3)),
        slip_est=np.empty((N, keep, 2)),
        u=np.empty((N, keep, 2)),
        cmd=np.empty((N, keep, 2)),
        wheels=np.empty((N, keep, 2)),
        motor=np.empty((N, keep, 2)),
        sums=sums,
        clipped=np.zeros(n, dtype=np.int64),
        diverged_at=np.full(n, N + 1, dtype=np.int64),
    )


def ready(law: KernelLaw, plant: Plant, spec: MetricSpec, keep: int, out: Outputs) -> None:
    """Make the kernel ready for these arguments, untimed: compile it for their types (or load
    it from the disk cache), then run it once on one run and one step of the same types, which
    pays what a first call costs besides (~10 ms after a cache load)."""
    kernel.compile(tuple(typeof(a) for a in (law, plant, spec, keep, out)))
    one = plant._replace(
        ref_poses=plant.ref_poses[:2],
        ref_wheels=plant.ref_wheels[:1],
        slip=plant.slip[:1, :1],
        z=plant.z[:1, :1],
        runs=1,
    )
    kernel(law, one, spec, min(keep, 1), _outputs(1, 1, min(keep, 1)))


def plant_fields(pl, sc) -> dict:
    """The :class:`Plant` fields of the imperfections ``pl``
    (:class:`~slipbench.closedloop.plant.PlantModel`) of scenario ``sc``, typed as the kernel
    is compiled for (one specialisation whatever the values)."""
    T = float(sc.sample_time)
    q, g = pl.lag(T)
    return {
        "input_delay": int(pl.input_delay),
        "ramp": float(pl.ramp(T)),
        "lag_decay": float(q),
        "lag_gain": float(g),
        "lags": bool(pl.lags),
        "substeps": int(pl.substeps),
        "plant_wheel_base": float(pl.wheel_base(sc.wheel_base)),
        "wheel_scale": np.array(pl.wheel_scale(), dtype=float),
        "motor0": np.array(pl.initial_motor(sc.ref_wheels[0], sc.max_wheel_speed), dtype=float),
    }


def run_kernel(
    law: KernelLaw,
    sc,
    slip_true: NDArray,
    z: NDArray,
    pose0: NDArray,
    spec: MetricSpec,
    keep: int,
    runs: int,
    seed: int,
    first: int = 0,
) -> tuple[Outputs, float]:
    """Advance ``runs`` runs of scenario ``sc`` with the compiled kernel.

    ``z`` (N, n, 7) noise (run-major memory is read without a copy), or None: the kernel
    computes the counter-based normals of runs ``first ..`` of ``seed`` itself; traces are
    returned for the first ``keep`` runs, the streamed sums for all of them.  Returns the
    outputs and the wall time [s] of the loop alone (the kernel's compile or cache load is
    done before it).
    """
    N, n = sc.steps, int(runs)
    counter = z is None
    key0, key1 = seed_key(seed)
    z = np.empty((0, 0, 7)) if counter else np.ascontiguousarray(z.transpose(1, 0, 2))
    slip = slip_true if slip_true.ndim == 3 else slip_true[:, None, :]
    if slip.shape[1] != n:  # one deterministic slip for every run: (N, 1, 2)
        slip = slip[:, :1, :]
    keep = min(int(keep), n)
    lo, hi = (float(v) for v in sc.slip_bounds)
    plant = Plant(
        ref_poses=np.ascontiguousarray(sc.ref_poses),
        ref_wheels=np.ascontiguousarray(sc.ref_wheels),
        slip=np.ascontiguousarray(slip),
        z=z,  # a view when z came from run_noise
        runs=n,
        counter=counter,
        key0=np.uint64(key0),
        key1=np.uint64(key1),
        first=np.uint64(first),
        pose0=np.asarray(pose0, dtype=float),
        noise_std=np.array([sc.position_std, sc.position_std, sc.heading_std, sc.slip_std]),
        slip_lo=lo,
        slip_hi=hi,
        max_wheel_speed=float(sc.max_wheel_speed),
        wheel_base=float(sc.wheel_base),
        sample_time=float(sc.sample_time),
        slip_error_bound=float(sc.slip_error_bound),
        **plant_fields(sc.plant, sc),
    )
    spec = MetricSpec.of(*spec)
    out = _outputs(N, n, keep)
    ready(law, plant, spec, keep, out)
    t0 = time.perf_counter()
    kernel(law, plant, spec, keep, out)
    return out, time.perf_counter() - t0
