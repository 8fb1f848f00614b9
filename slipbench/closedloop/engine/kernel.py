"""The compiled closed loop: one numba kernel for every controller, run-parallel and vectorised.

The numpy loop of :func:`slipbench.closedloop.simulate.simulate` is the readable reference;
this kernel does the same arithmetic for a block of :data:`BLOCK` runs at a time (chunks of
blocks on threads, :func:`launch`; each block owned by one thread). Within a block the runs sit
side by side as structure of arrays (one row of a scratch array per quantity, one column per
run), every step is a sequence of loops over the block's runs with branches written as selects,
and sin/cos are the branch-free polynomials of :mod:`~slipbench.closedloop.engine.maths` (the
numpy noise's own, from one source), so LLVM runs several runs per vector instruction. The
noise is computed in the loop from the counter-based generator
(:mod:`~slipbench.closedloop.engine.noise`, the same bits as the numpy loop draws) unless an
array is given. A run that stopped (diverged) keeps being computed, masked: its state and sums
no longer change.

**The engines' contract:** every trace sample and streamed sum within 1e-12 relative of the
reference (to the larger of the value and the largest magnitude of its trace or sum column),
and identical integers (clip counts, divergence samples); not bit-identical, since
the kernel's sin/cos (within 1 ulp of libm) are not libm's.  A run's traces are bit-identical
whatever the number of threads and the batch it is in.  ``fastmath`` is off: NaN and
infinity handling is kept.

**The traction plant** (:mod:`~slipbench.closedloop.plants.traction`,
``KernelScenario.traction``) runs in
the same loop: after the law and the delay, ramp and saturation, each sub-step does the numpy
step's arithmetic operation for operation (:func:`traction_step`; the floor under each wheel
from the patches, :func:`floor_under`), the measured slip of sample k becomes the estimate's
source at k + 1, and the physics sums are streamed into ``Outputs.physics``.  Same contract
(tests/closedloop/engine/test_kernel.py: every law on a floor with a wet patch); where a law's
command steps spin its wheels out on a whole floor of low friction (mu 0.3)
the loop amplifies the 1-ulp sin/cos differences to ~4e-9.  On the kinematic plant its rows
and outputs are untouched and empty: that path's arithmetic, and so its traces, are those of
the kernel without it.

The entry is ``launch(law, plant, spec, keep, out)``, each a named tuple of arrays:
:class:`~slipbench.closedloop.engine.laws.KernelLaw` (the controller, from its
``kernel_law()``), :class:`KernelScenario` (the scenario; :class:`TractionScenario` for the traction
plant), :class:`~slipbench.closedloop.traces.MetricSpec` (what the streamed sums need, and
the divergence limit) and :class:`Outputs`; it calls the compiled :func:`kernel` (chunks of
blocks, :func:`run_block` each) from threads.  The kernel is compiled for the law's and the
plant's classes: one specialisation per (law, plant), compiled when first used.

**A slip estimator** (``simulation.estimator: ekf | interval``) runs in the same loop, on
both plants: :mod:`~slipbench.closedloop.engine.estimating` holds its rows, its sensors and its
steps; the kernel calls it at three places of a step (the estimate served, the truth before
the kinematic plant's step, the bound scored and the sensors and estimator after the plant's
step).  Same contract for the traces; since the estimate feeds back through the law, the two
engines' traces drift apart faster (~5e-14 of their scale over 200 samples, against ~1e-15
with the oracle), so a sum that is one sample of a trace or of a difference of two (the final
error, the largest slip estimate error) is held to its trace's scale
(tests/closedloop/engine/test_kernel.py).  Without an estimator its rows are allocated and
not touched.

**The law** of a step is the registered kernel law of ``law``'s class
(:func:`~slipbench.closedloop.engine.laws.command`, that law compiled into the step): each
controller's module holds its kernel law beside its numpy law, and nothing here names a
controller.

Compiled code is cached on disk (:mod:`~slipbench.closedloop.engine.compiler`: slipbench's own
directory, keyed on every source the kernel is compiled from, the laws' modules and the
constants' modules among them, so no edit or new law loads a stale kernel); every function is
decorated with :func:`~slipbench.closedloop.engine.compiler.jit`: no disk cache when that
directory cannot be written, and a cache that cannot be read raises
:class:`~slipbench.errors.KernelCacheError` (the simulation then runs the numpy engine) while
one that cannot be written is said and skipped.
"""

from __future__ import annotations

import os
import re
import time
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numba
import numpy as np
from numba import typeof, types
from numba.extending import overload
from numpy.typing import NDArray

from slipbench.closedloop import sensors, traces
from slipbench.closedloop.engine import compiler, laws
from slipbench.closedloop.engine import estimating as est
from slipbench.closedloop.engine.compiler import jit
from slipbench.closedloop.engine.inlined import inlined
from slipbench.closedloop.engine.laws import KernelLaw, command
from slipbench.closedloop.engine.maths import clip, rint, sin_cos, sinc
from slipbench.closedloop.engine.noise import normal_pair, seed_key
from slipbench.closedloop.plants import traction
from slipbench.closedloop.plants.traction import MIN_RIM_DISTANCE, Traction
from slipbench.closedloop.traces import N_SUMS, MetricSpec, sum_index, within_limit

__all__ = [
    "KernelScenario",
    "Outputs",
    "TractionScenario",
    "arguments",
    "every_example",
    "example_arguments",
    "is_cached",
    "run_kernel",
    "signature",
    "signatures",
]

# the kernel reads these modules' constants (SUM_COLUMNS, MIN_RIM_DISTANCE): in its cache key
compiler.depends_on(traces, traction, sensors)

TWO_PI = 2.0 * np.pi
PI = np.pi
#: Runs per block: one thread advances a block through time, so its trace writes stay close.
BLOCK = 64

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


class KernelScenario(NamedTuple):
    """The scenario as the kernel sees it.

    ``ref_poses`` (N + 1, 3), ``ref_wheels`` (N, 2), ``slip`` (N, n or 1, 2) true slip (one
    column: the same for every run), ``z`` (n, N, 7) noise, run-major, when ``counter`` is
    False; with ``counter`` the kernel computes it (``z`` is then empty): run ``i`` is run
    ``first + i`` of the Philox key (``key0``, ``key1``) of
    :mod:`~slipbench.closedloop.engine.noise`; ``runs`` n; ``pose0`` (3,),
    ``noise_std`` (4,) = (position, position, heading, slip); the slip box, v^M, b, T_m and
    the bound of the slip estimate error (``inf``: unbounded).  ``wheel_base`` is the design's
    (the laws believe it); the imperfections of :class:`~slipbench.closedloop.plant.PlantModel`
    follow: the delay d [samples], the ramp a T_m per sample (``inf``: none), the lag's
    sub-step constants (q, g) of :meth:`~slipbench.closedloop.plant.PlantModel.lag` and whether
    it lags, the sub-steps S, the plant's wheel base and the radius scales (2,), and the rim
    speeds at t_0 (2,).  ``traction`` runs the traction plant of
    :mod:`~slipbench.closedloop.plants.traction` on the rim speeds (``slip`` is then not read:
    the slip is measured), with its constants: the robot's mass m [kg], the load N on each
    wheel [N], the motor's thrust ``tau / r_i`` per wheel (2,) [N], and the floor: mu and c_rr,
    the patches (k, 4) and each patch's mu and c_rr (k,) (k may be 0); the kinematic plant
    gives zeros there.  ``estimator`` is the slip estimator of
    :mod:`~slipbench.closedloop.engine.estimating` (``NONE``: the oracle; ``EKF``,
    ``INTERVAL``), with the speed source's ``latency`` L [samples], the constants of its
    sensors and its step (``sensing``) and the sensors' sample counts per step
    (``sensing_counts`` (N, 3)); without one they are zeros.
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
    traction: bool
    mass: float
    load: float
    motor_force: NDArray
    friction: float
    rolling: float
    patches: NDArray
    patch_friction: NDArray
    patch_rolling: NDArray
    estimator: int
    latency: int
    sensing: NDArray
    sensing_counts: NDArray


class TractionScenario(KernelScenario):
    """The :class:`KernelScenario` of the traction plant (``traction`` True): a class of its own, so
    its numba type says which plant the kernel is compiled for (one specialisation each; the
    kinematic plant's kernel has none of the traction plant's code)."""

    __slots__ = ()


class Outputs(NamedTuple):
    """What the kernel writes: time-major traces of the runs ``i < keep`` (as in
    :class:`~slipbench.closedloop.traces.Traces`), and for every run the streamed ``sums``
    (n, N_SUMS), the ``clipped`` slip estimates and ``diverged_at``.  The traction plant
    also writes the measured ``slip`` (N, keep, 2), the ``lateral_skid`` (N, keep) and, for
    every run, the sums of :data:`~slipbench.closedloop.traces.PHYSICS_SUM_COLUMNS` in
    ``physics`` (n, 2); on the kinematic plant those three are empty.  A slip estimator writes
    its bound ``slip_bound`` (N, keep, 2) and, for every run, the sums of
    :data:`~slipbench.closedloop.traces.ESTIMATOR_SUM_COLUMNS` in ``estimator`` (n, 8);
    without one both are empty."""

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
    slip: NDArray
    lateral_skid: NDArray
    physics: NDArray
    slip_bound: NDArray
    estimator: NDArray


inside_limit = inlined(within_limit)


# Rows of a block's scratch V (NROWS, BLOCK): the runs' state and each step's intermediate
# values, structure of arrays (one row per quantity, one column per run of the block).
# The law's rows (laws: the measured error and the slip estimate in, the command out, and the
# law's own from SCRATCH) sit among them.
X, Y, TH, A0, A1, MO0, MO1, P0, P1, P2, P3, DEAD, COUNT, ALIVE = range(14)
Z0, Z1, Z2, Z3, Z4 = range(14, 19)
E0, E1, E2, EST0, EST1 = laws.E0, laws.E1, laws.E2, laws.EST0, laws.EST1
SR, SL = 24, 25  # the true slip
O0, O1, O2, O3 = laws.O0, laws.O1, laws.O2, laws.O3
ET0, ET1, ET2 = range(laws.SCRATCH + laws.SCRATCH_ROWS, laws.SCRATCH + laws.SCRATCH_ROWS + 3)
# (ET: the true error at the end of the step)
# the traction plant: ground speeds of the contact points, lateral speed, the sample's ground
# and rim distances and summed |lateral speed|, the floor under each wheel, and the physics
# sums (slips outside the design range, largest skid)
GR0, GR1, LAT, GD0, GD1, RD0, RD1, SKD = range(55, 63)
MU0, MU1, CRR0, CRR1, OUTS, SKMAX, YAW = range(63, 70)
NROWS = 70
#: The measured slip is undefined (recorded as 0) below this rim distance [m].
MIN_RIM = MIN_RIM_DISTANCE


@inlined
def error_at(V, S, spec, j, k, N, xr, yr, thr, x, y, th, alive):
    """Stream sample ``k`` of run ``j``'s true error (6) into its sums S (see
    traces.SUM_COLUMNS) when ``alive``; returns (e0, e1, e2), branch-free."""
    s, c = sin_cos(th)
    dx = xr - x
    dy = yr - y
    dth = thr - th
    dth = dth - TWO_PI * rint(dth / TWO_PI)
    e0 = c * dx + s * dy
    e1 = -s * dx + c * dy
    e2 = dth
    P = spec.P
    emax = spec.error_max
    finite = np.isfinite(e0) & np.isfinite(e1) & np.isfinite(e2)
    S[SQ, j] += e0 * e0 if alive & ~np.isnan(e0) else 0.0
    S[SQ + 1, j] += e1 * e1 if alive & ~np.isnan(e1) else 0.0
    S[SQ + 2, j] += e2 * e2 if alive & ~np.isnan(e2) else 0.0
    S[ABS_E_Y, j] += abs(e1) if alive & (k < N) & ~np.isnan(e1) else 0.0
    last = alive & ((k == 0) | finite)
    S[LAST, j] = e0 if last else S[LAST, j]
    S[LAST + 1, j] = e1 if last else S[LAST + 1, j]
    S[LAST + 2, j] = e2 if last else S[LAST + 2, j]
    ok = alive & finite
    S[VALID, j] += 1.0 if ok else 0.0
    a0, a1, a2 = abs(e0), abs(e1), abs(e2)
    S[MAX_ABS, j] = a0 if ok & (a0 > S[MAX_ABS, j]) else S[MAX_ABS, j]
    S[MAX_ABS + 1, j] = a1 if ok & (a1 > S[MAX_ABS + 1, j]) else S[MAX_ABS + 1, j]
    S[MAX_ABS + 2, j] = a2 if ok & (a2 > S[MAX_ABS + 2, j]) else S[MAX_ABS + 2, j]
    level = 0.0
    level += e0 * P[0, 0] * e0
    level += e0 * P[0, 1] * e1
    level += e0 * P[0, 2] * e2
    level += e1 * P[1, 0] * e0
    level += e1 * P[1, 1] * e1
    level += e1 * P[1, 2] * e2
    level += e2 * P[2, 0] * e0
    level += e2 * P[2, 1] * e1
    level += e2 * P[2, 2] * e2
    inside = level <= 1.0
    S[INSIDE, j] += 1.0 if ok & inside else 0.0
    S[STARTED_INSIDE, j] = 1.0 if ok & inside & (k == 0) else S[STARTED_INSIDE, j]
    left = alive & (k > 0) & (S[STARTED_INSIDE, j] > 0.0) & (~finite | ~inside)
    S[LEFT_ELLIPSOID, j] = 1.0 if left else S[LEFT_ELLIPSOID, j]
    out = (a0 > emax[0]) | (a1 > emax[1]) | (a2 > emax[2])
    S[VIOLATING, j] += 1.0 if ok & out else 0.0
    return e0, e1, e2


@inlined
def arc(V, j, c0, c1, sr, sl, bp, h, alive):
    """One exact arc of (3) over ``h`` for run ``j`` of rim speeds (c0, c1) (when alive)."""
    x, y, th = V[X, j], V[Y, j], V[TH, j]
    ef0 = c0 * (1.0 - sr)
    ef1 = c1 * (1.0 - sl)
    v = 0.5 * (ef0 + ef1)
    omega = (ef0 - ef1) / bp
    half = 0.5 * omega * h
    chord = v * h * sinc(half / PI)
    s, c = sin_cos(th + half)
    V[X, j] = x + chord * c if alive else x
    V[Y, j] = y + chord * s if alive else y
    V[TH, j] = th + 2.0 * half if alive else th


@inlined
def floor_under(V, j, plant, bp):
    """Rows MU0, MU1, CRR0, CRR1: mu and c_rr under run ``j``'s contact points (right at
    ``-b/2`` on the body's y axis); the last patch listed that holds a point wins
    (Terrain.at)."""
    half = 0.5 * bp
    x, y = V[X, j], V[Y, j]
    s, c = sin_cos(V[TH, j])
    x0, y0 = x + half * s, y - half * c
    x1, y1 = x - half * s, y + half * c
    mu0 = mu1 = plant.friction
    cr0 = cr1 = plant.rolling
    box, pm, pc = plant.patches, plant.patch_friction, plant.patch_rolling
    for p in range(box.shape[0]):
        in0 = (x0 >= box[p, 0]) & (x0 <= box[p, 1]) & (y0 >= box[p, 2]) & (y0 <= box[p, 3])
        in1 = (x1 >= box[p, 0]) & (x1 <= box[p, 1]) & (y1 >= box[p, 2]) & (y1 <= box[p, 3])
        mu0 = pm[p] if in0 else mu0
        cr0 = pc[p] if in0 else cr0
        mu1 = pm[p] if in1 else mu1
        cr1 = pc[p] if in1 else cr1
    V[MU0, j], V[MU1, j], V[CRR0, j], V[CRR1, j] = mu0, mu1, cr0, cr1


@inlined
def wheel_force(g, mean, end, mu, crr, share, turn, load, wm, motor_force, h, wm_h, h_wm):
    """One wheel of one sub-step of the traction plant (plants.traction.advance, steps 1-3):
    (new ground speed, rim speed, motor state, lateral force, whether that force is its
    share of the lateral demand)."""
    grip = mu * load
    resist = crr * load if mean > 0.0 else 0.0
    need = wm_h * (mean - g) - wm * turn + resist
    stalls = (abs(need) > motor_force) & (motor_force < grip)
    motor_thrust = clip(need, -motor_force, motor_force)
    left = np.sqrt(max(grip * grip - motor_thrust * motor_thrust, 0.0))
    norm = np.sqrt(need * need + share * share)
    scale = grip / norm if norm > grip else 1.0
    thrust = motor_thrust if stalls else need * scale
    side = clip(share, -left, left) if stalls else share * scale
    holds = ~stalls & (norm <= grip)
    free = g + h_wm * thrust + h * turn
    stop = h_wm * resist
    ground = mean if holds else free - clip(free, -stop, stop)
    rim = ground if stalls else mean
    motor = ground if stalls else end
    return ground, rim, motor, side, side == share


@inlined
def traction_step(V, j, mean0, mean1, end0, end1, plant, bp, h, alive):
    """One sub-step of the traction plant for run ``j`` (when alive), the arithmetic of
    :func:`slipbench.closedloop.plants.traction.advance`: the forces that would make every
    contact grip, projected on the friction circles, the new velocities, the exact motion
    of the body twist, the sample's sums."""
    m, load = plant.mass, plant.load
    wm = 0.5 * m
    wm_h, h_wm, m_h, h_m = wm / h, h / wm, m / h, h / m  # loop constants: hoisted
    g0, g1, w = V[GR0, j], V[GR1, j], V[LAT, j]
    turn = V[YAW, j] * w  # the yaw rate of the ground speeds (g0 - g1) / b, carried
    u_rim = 0.5 * (mean0 + mean1)
    yaw_rim = (mean0 - mean1) / bp
    need_y = m * (yaw_rim * u_rim) - m_h * w
    mu0, mu1 = V[MU0, j], V[MU1, j]
    share0 = need_y * (mu0 / (mu0 + mu1))
    share1 = need_y * (mu1 / (mu0 + mu1))
    f = plant.motor_force
    n0, rim0, mo0, side0, met0 = wheel_force(
        g0, mean0, end0, mu0, V[CRR0, j], share0, turn, load, wm, f[0], h, wm_h, h_wm
    )
    n1, rim1, mo1, side1, met1 = wheel_force(
        g1, mean1, end1, mu1, V[CRR1, j], share1, turn, load, wm, f[1], h, wm_h, h_wm
    )
    u = 0.5 * (n0 + n1)
    yaw = (n0 - n1) / bp
    central = yaw * u
    nw = 0.0 if met0 & met1 else w + h_m * (side0 + side1) - h * central
    half = 0.5 * yaw * h
    arc = sinc(half / PI)
    chord = u * h * arc
    drift = nw * h * arc
    x, y, th = V[X, j], V[Y, j], V[TH, j]
    s, c = sin_cos(th + half)
    V[X, j] = x + chord * c - drift * s if alive else x
    V[Y, j] = y + chord * s + drift * c if alive else y
    V[TH, j] = th + 2.0 * half if alive else th
    V[GR0, j] = n0 if alive else g0
    V[GR1, j] = n1 if alive else g1
    V[LAT, j] = nw if alive else w
    V[YAW, j] = yaw if alive else V[YAW, j]
    V[MO0, j] = mo0 if alive else V[MO0, j]
    V[MO1, j] = mo1 if alive else V[MO1, j]
    V[RD0, j] += rim0 * h
    V[RD1, j] += rim1 * h
    V[GD0, j] += n0 * h
    V[GD1, j] += n1 * h
    V[SKD, j] += abs(nw)


def traction_sample(V, S, plant, m):
    """The traction plant over one sample for the ``m`` runs of a block (compiled only: the
    kernel's :func:`_traction_sample` for a :class:`TractionScenario`, nothing for the kinematic
    :class:`KernelScenario`, so that plant's kernels do not compile it)."""


def _traction_sample(V, S, plant, m):
    """:func:`slipbench.closedloop.plants.traction.advance` over one sample: S sub-steps of the
    traction-limited body, then the measured slip and skid, their sums and the slip error."""
    substeps, bp = plant.substeps, plant.plant_wheel_base
    h = plant.sample_time / substeps
    sc0, sc1 = plant.wheel_scale[0], plant.wheel_scale[1]
    lags, q, g = plant.lags, plant.lag_decay, plant.lag_gain
    slip_lo, slip_hi = plant.slip_lo, plant.slip_hi
    patches = plant.patches.shape[0] > 0
    for j in range(m):
        V[GD0, j], V[GD1, j], V[RD0, j], V[RD1, j], V[SKD, j] = 0.0, 0.0, 0.0, 0.0, 0.0
    for _ in range(substeps):
        if patches:
            for j in range(m):
                floor_under(V, j, plant, bp)
        for j in range(m):
            alive = V[ALIVE, j] != 0.0
            c0 = V[A0, j] * sc0
            c1 = V[A1, j] * sc1
            gap0 = V[MO0, j] - c0
            gap1 = V[MO1, j] - c1
            mean0 = c0 + gap0 * g if lags else c0
            mean1 = c1 + gap1 * g if lags else c1
            end0 = c0 + gap0 * q if lags else c0
            end1 = c1 + gap1 * q if lags else c1
            traction_step(V, j, mean0, mean1, end0, end1, plant, bp, h, alive)
    for j in range(m):  # the measured slip and skid, their sums and the slip error
        alive = V[ALIVE, j] != 0.0
        r0, r1 = V[RD0, j], V[RD1, j]
        ok0 = abs(r0) >= MIN_RIM
        ok1 = abs(r1) >= MIN_RIM
        s0 = 1.0 - V[GD0, j] / (r0 if ok0 else 1.0) if ok0 else 0.0
        s1 = 1.0 - V[GD1, j] / (r1 if ok1 else 1.0) if ok1 else 0.0
        skid = V[SKD, j] / substeps
        V[SR, j] = s0 if alive else V[SR, j]
        V[SL, j] = s1 if alive else V[SL, j]
        V[SKD, j] = skid
        far = (1.0 if (s0 < slip_lo) | (s0 > slip_hi) else 0.0) + (
            1.0 if (s1 < slip_lo) | (s1 > slip_hi) else 0.0
        )
        V[OUTS, j] += far if alive else 0.0
        V[SKMAX, j] = skid if alive & (skid > V[SKMAX, j]) else V[SKMAX, j]
        d0 = abs(V[EST0, j] - s0)
        d1 = abs(V[EST1, j] - s1)
        top = S[SLIP_ERROR, j]
        top = d0 if alive & (d0 > top) else top
        S[SLIP_ERROR, j] = d1 if alive & (d1 > top) else top


@overload(traction_sample, jit_options=compiler.OPTIONS)
def _traction_sample_compiled(V, S, plant, m):
    if getattr(plant, "instance_class", None) is TractionScenario:
        return _traction_sample
    return lambda V, S, plant, m: None


@jit()
def run_block(law, plant, spec, keep, out, blk):
    """Advance the runs of block ``blk`` (runs ``BLOCK blk ..``) through every step: the runs
    of the block side by side (rows of V, one column per run), each loop over them
    branch-free so LLVM vectorises it; a run that stopped keeps computing, masked."""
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
    grips = plant.traction  # the traction plant, else the kinematic one
    kinematic = not grips
    delay, ramp, substeps = plant.input_delay, plant.ramp, plant.substeps
    ramps = ramp < np.inf
    lags, q, g = plant.lags, plant.lag_decay, plant.lag_gain
    bp, scale, motor0 = plant.plant_wheel_base, plant.wheel_scale, plant.motor0
    sc0, sc1 = scale[0], scale[1]
    h = dt / substeps
    exact = substeps == 1 and not lags  # zoh_step with the true slip: one exact arc
    N = ref_wheels.shape[0]
    n = plant.runs
    counter, key0, key1, first = plant.counter, plant.key0, plant.key1, plant.first
    per_run = slip.shape[1] > 1  # else one deterministic slip for all runs
    i0 = blk * BLOCK
    m = min(n, i0 + BLOCK) - i0
    kept = max(0, min(m, keep - i0))  # the block's runs whose traces are kept: j < kept
    V = np.zeros((NROWS, BLOCK))
    S = np.zeros((N_SUMS, BLOCK))
    BUF = np.zeros((max(delay, 1), 2, BLOCK))  # the last d commands, slot k % d: the delay line
    # the sensors and the slip estimator (engine.estimating): their rows, history and pipe
    estimating = plant.estimator != est.NONE
    slots = plant.latency + 1
    E = np.zeros((est.EROWS, BLOCK))
    HIST = np.zeros((slots, 3, BLOCK))
    PIPE = np.zeros((slots, 2, BLOCK))
    HC = np.zeros(slots, dtype=np.int64)
    if estimating:
        est.start(plant, E, m)
    tolerance = spec.slip_tolerance
    for j in range(m):
        for c in range(N_SUMS):
            S[c, j] = sums[i0 + j, c]
    apply0 = clip(ref_wheels[0, 0], 0.0, vmax)
    apply1 = clip(ref_wheels[0, 1], 0.0, vmax)
    xr, yr, thr = ref_poses[0, 0], ref_poses[0, 1], ref_poses[0, 2]
    for j in range(m):
        V[X, j], V[Y, j], V[TH, j] = pose0[0], pose0[1], pose0[2]
        V[A0, j], V[A1, j] = apply0, apply1
        V[MO0, j], V[MO1, j] = motor0[0], motor0[1]
        # the traction plant moves with the rim speeds at t_0, on its one floor (no patches)
        V[GR0, j], V[GR1, j] = motor0[0], motor0[1]
        V[YAW, j] = (motor0[0] - motor0[1]) / bp
        V[MU0, j], V[MU1, j] = plant.friction, plant.friction
        V[CRR0, j], V[CRR1, j] = plant.rolling, plant.rolling
        V[SKMAX, j] = -np.inf
        x, y, th = pose0[0], pose0[1], pose0[2]
        e0, e1, e2 = error_at(V, S, spec, j, 0, N, xr, yr, thr, x, y, th, True)
        V[E0, j], V[E1, j], V[E2, j] = e0, e1, e2
        V[DEAD, j] = N + 1.0 if inside_limit(e0, e1, e2, limit) else 0.0
    for j in range(kept):
        for c in range(3):
            pose[0, i0 + j, c] = pose0[c]
        e_true[0, i0 + j, 0] = V[E0, j]
        e_true[0, i0 + j, 1] = V[E1, j]
        e_true[0, i0 + j, 2] = V[E2, j]
    sk = np.uint64(0)
    for k in range(N):
        # the noise of sample k: the counter-based normals, or the given array
        if counter:
            sk = np.uint64(k)
            for j in range(m):
                run = first + np.uint64(i0 + j)
                V[Z0, j], V[Z1, j] = normal_pair(key0, key1, run, sk, np.uint64(0))
                V[Z2, j], V[Z3, j] = normal_pair(key0, key1, run, sk, np.uint64(1))
                V[Z4, j], _ = normal_pair(key0, key1, run, sk, np.uint64(2))
        else:
            for j in range(m):
                for c in range(5):
                    V[Z0 + c, j] = z[i0 + j, k, c]
        # measure, estimate the slip
        xr, yr, thr = ref_poses[k, 0], ref_poses[k, 1], ref_poses[k, 2]
        fk = float(k)
        # the true slip (a load only under a condition would keep LLVM from vectorising); the
        # traction plant's rows SR, SL hold the slip measured over sample k - 1 (0 at k = 0)
        if grips:
            pass
        elif per_run:
            for j in range(m):
                V[SR, j], V[SL, j] = slip[k, i0 + j, 0], slip[k, i0 + j, 1]
        else:
            sr_all, sl_all = slip[k, 0, 0], slip[k, 0, 1]
            for j in range(m):
                V[SR, j], V[SL, j] = sr_all, sl_all
        for j in range(m):
            alive = V[DEAD, j] > fk
            V[ALIVE, j] = 1.0 if alive else 0.0
            sr, sl = V[SR, j], V[SL, j]
            x = V[X, j] + std[0] * V[Z0, j]
            y = V[Y, j] + std[1] * V[Z1, j]
            th = V[TH, j] + std[2] * V[Z2, j]
            s, c = sin_cos(th)
            dx = xr - x
            dy = yr - y
            dth = thr - th
            V[E0, j] = c * dx + s * dy
            V[E1, j] = -s * dx + c * dy
            V[E2, j] = dth - TWO_PI * rint(dth / TWO_PI)
            raw0 = sr + clip(std[3] * V[Z3, j], -bound, bound)
            raw1 = sl + clip(std[3] * V[Z4, j], -bound, bound)
            raw0 = E[est.NEXT0, j] if estimating else raw0  # the estimator's, for sample k
            raw1 = E[est.NEXT1, j] if estimating else raw1
            est0 = clip(raw0, slip_lo, slip_hi)
            est1 = clip(raw1, slip_lo, slip_hi)
            V[EST0, j], V[EST1, j] = est0, est1
            clips = (1.0 if est0 != raw0 else 0.0) + (1.0 if est1 != raw1 else 0.0)
            V[COUNT, j] += clips if alive else 0.0
            d0 = abs(est0 - sr)  # NaN compares false: skipped, as the reference's nanmax
            d1 = abs(est1 - sl)
            top = S[SLIP_ERROR, j]
            scored = alive & kinematic  # the traction plant's: after its step (measured)
            top = d0 if scored & (d0 > top) else top
            S[SLIP_ERROR, j] = d1 if scored & (d1 > top) else top
        command(law, V, m, b, ref_wheels[k, 0], ref_wheels[k, 1])
        # the plant (closedloop.plant): delay, ramp, saturation, radius scale, lag, (3)
        slot = k % delay if delay > 0 else 0
        delayed = delay > 0 and k >= delay
        early = delay > 0 and k < delay
        rw0, rw1 = ref_wheels[k, 0], ref_wheels[k, 1]
        for j in range(m):
            alive = V[ALIVE, j] != 0.0
            o0, o1 = V[O0, j], V[O1, j]
            b0, b1 = BUF[slot, 0, j], BUF[slot, 1, j]  # loaded whatever the delay: a select
            w0 = b0 if delayed else (rw0 if early else o0)
            w1 = b1 if delayed else (rw1 if early else o1)
            BUF[slot, 0, j] = o0
            BUF[slot, 1, j] = o1
            p0, p1 = V[A0, j], V[A1, j]
            w0 = clip(w0, p0 - ramp, p0 + ramp) if ramps else w0
            w1 = clip(w1, p1 - ramp, p1 + ramp) if ramps else w1
            a0 = clip(w0, 0.0, vmax)
            a1 = clip(w1, 0.0, vmax)
            V[A0, j] = a0 if alive else p0
            V[A1, j] = a1 if alive else p1
            # wheel commands and the total variations (before the state moves on)
            S[CMD_VALID, j] += 1.0 if alive & np.isfinite(o0) & np.isfinite(o1) else 0.0
            sat = (1.0 if (o0 < 0.0) | (o0 > v_sat) else 0.0) + (
                1.0 if (o1 < 0.0) | (o1 > v_sat) else 0.0
            )
            S[SATURATED, j] += sat if alive else 0.0
            tv_on = alive & (k > 0)
            d = abs(a0 - V[P0, j])
            S[WHEEL_TV, j] += d if tv_on & ~np.isnan(d) else 0.0
            d = abs(a1 - V[P1, j])
            S[WHEEL_TV, j] += d if tv_on & ~np.isnan(d) else 0.0
            d = abs(V[O2, j] - V[P2, j])
            S[VIRTUAL_TV, j] += d if tv_on & ~np.isnan(d) else 0.0
            d = abs(V[O3, j] - V[P3, j])
            S[VIRTUAL_TV, j] += d if tv_on & ~np.isnan(d) else 0.0
            V[P0, j] = a0 if alive else V[P0, j]
            V[P1, j] = a1 if alive else V[P1, j]
            V[P2, j] = V[O2, j] if alive else V[P2, j]
            V[P3, j] = V[O3, j] if alive else V[P3, j]
        if estimating:  # what the sensors see: the heading at the sample's start, (3)'s motion
            for j in range(m):
                E[est.TH0, j] = V[TH, j]
            if kinematic:
                for j in range(m):
                    c0, c1 = V[A0, j] * sc0, V[A1, j] * sc1
                    m0, m1, sr, sl = V[MO0, j], V[MO1, j], V[SR, j], V[SL, j]
                    est.kinematic_truth(
                        E, j, c0, c1, m0, m1, sr, sl, bp, sc0, sc1, q, g, lags, substeps
                    )
        if grips:  # plants.traction.advance: S sub-steps of the traction-limited body
            traction_sample(V, S, plant, m)
        elif exact:
            for j in range(m):
                alive = V[ALIVE, j] != 0.0
                c0 = V[A0, j] * sc0
                c1 = V[A1, j] * sc1
                arc(V, j, c0, c1, V[SR, j], V[SL, j], bp, dt, alive)
                V[MO0, j] = c0 if alive else V[MO0, j]
                V[MO1, j] = c1 if alive else V[MO1, j]
        else:  # plant.advance: S exact arcs of the sub-steps' mean rim speeds
            for _ in range(substeps):
                for j in range(m):
                    alive = V[ALIVE, j] != 0.0
                    c0 = V[A0, j] * sc0
                    c1 = V[A1, j] * sc1
                    m0, m1 = V[MO0, j], V[MO1, j]
                    gap0 = m0 - c0
                    gap1 = m1 - c1
                    mean0 = c0 + gap0 * g if lags else c0
                    mean1 = c1 + gap1 * g if lags else c1
                    V[MO0, j] = (c0 + gap0 * q if lags else c0) if alive else m0
                    V[MO1, j] = (c1 + gap1 * q if lags else c1) if alive else m1
                    arc(V, j, mean0, mean1, V[SR, j], V[SL, j], bp, h, alive)
        if estimating:  # the bound served and its sums; the sensors and the estimator step
            if grips:
                for j in range(m):
                    rd0, rd1, gd0, gd1 = V[RD0, j], V[RD1, j], V[GD0, j], V[GD1, j]
                    est.traction_truth(E, j, rd0, rd1, gd0, gd1, V[TH, j], dt, sc0, sc1)
            for j in range(m):
                alive = V[ALIVE, j] != 0.0
                e0, e1, sr, sl = V[EST0, j], V[EST1, j], V[SR, j], V[SL, j]
                est.score(E, j, e0, e1, sr, sl, alive, tolerance)
            est.advance(plant, E, HIST, PIPE, HC, m, k, i0)
        # the true error at sample k + 1, its sums, and the runs that stop there
        xr, yr, thr = ref_poses[k + 1, 0], ref_poses[k + 1, 1], ref_poses[k + 1, 2]
        for j in range(m):
            alive = V[ALIVE, j] != 0.0
            x, y, th = V[X, j], V[Y, j], V[TH, j]
            e0, e1, e2 = error_at(V, S, spec, j, k + 1, N, xr, yr, thr, x, y, th, alive)
            V[ET0, j], V[ET1, j], V[ET2, j] = e0, e1, e2
            stops = alive & ~inside_limit(e0, e1, e2, limit)
            V[DEAD, j] = fk + 1.0 if stops else V[DEAD, j]
        for j in range(kept):  # the kept runs' traces (the first runs of the first blocks)
            i = i0 + j
            if V[ALIVE, j] == 0.0:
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
                if grips:
                    out.slip[k, i, 0] = np.nan
                    out.slip[k, i, 1] = np.nan
                    out.lateral_skid[k, i] = np.nan
                if estimating:
                    out.slip_bound[k, i, 0] = np.nan
                    out.slip_bound[k, i, 1] = np.nan
                continue
            e_meas[k, i, 0], e_meas[k, i, 1], e_meas[k, i, 2] = V[E0, j], V[E1, j], V[E2, j]
            slip_est[k, i, 0], slip_est[k, i, 1] = V[EST0, j], V[EST1, j]
            u[k, i, 0], u[k, i, 1] = V[O2, j], V[O3, j]
            cmd[k, i, 0], cmd[k, i, 1] = V[O0, j], V[O1, j]
            wheels[k, i, 0], wheels[k, i, 1] = V[A0, j], V[A1, j]
            motor[k, i, 0], motor[k, i, 1] = V[MO0, j], V[MO1, j]
            pose[k + 1, i, 0], pose[k + 1, i, 1], pose[k + 1, i, 2] = V[X, j], V[Y, j], V[TH, j]
            e_true[k + 1, i, 0] = V[ET0, j]
            e_true[k + 1, i, 1] = V[ET1, j]
            e_true[k + 1, i, 2] = V[ET2, j]
            if grips:
                out.slip[k, i, 0], out.slip[k, i, 1] = V[SR, j], V[SL, j]
                out.lateral_skid[k, i] = V[SKD, j]
            if estimating:
                out.slip_bound[k, i, 0] = E[est.SERVED0, j]
                out.slip_bound[k, i, 1] = E[est.SERVED1, j]
    clipped, diverged_at = out.clipped, out.diverged_at
    for j in range(m):
        clipped[i0 + j] = np.int64(V[COUNT, j])
        diverged_at[i0 + j] = np.int64(V[DEAD, j])
        for c in range(N_SUMS):
            sums[i0 + j, c] = S[c, j]
    if grips:
        for j in range(m):
            out.physics[i0 + j, 0] = V[OUTS, j]
            out.physics[i0 + j, 1] = V[SKMAX, j]
    if estimating:
        for j in range(m):
            for c in range(est.N_SUMS):
                out.estimator[i0 + j, c] = E[est.SUM0 + c, j]


@jit(nogil=True)
def kernel(law, plant, spec, keep, out, lo, hi):
    """The runs of blocks ``lo .. hi - 1`` (:data:`BLOCK` runs each) of ``plant`` under
    ``law``, one block after another, without the GIL: :func:`launch` calls it from threads,
    each for chunks of blocks."""
    for blk in range(lo, hi):
        run_block(law, plant, spec, keep, out, blk)


#: Blocks per call of :func:`kernel` from a thread at most (more calls than threads, so a
#: thread slowed by the machine's other work takes fewer of them).
CHUNK_BLOCKS = 8


def launch(law, plant, spec, keep, out) -> None:
    """Every run of ``plant`` under ``law`` (the arguments of :func:`arguments`): the blocks
    in chunks, on ``numba.get_num_threads()`` threads (each chunk a call of :func:`kernel`,
    which holds no GIL).  A run's numbers do not depend on the thread or chunk it is in.

    Threads of Python rather than numba's ``prange``: the parallel loop of numba compiled the
    whole kernel a second and a third time in LLVM (10 of 20 s of a compile, issue 34)."""
    n_blocks = (plant.runs + BLOCK - 1) // BLOCK
    threads = min(numba.get_num_threads(), n_blocks)
    if threads <= 1:
        kernel(law, plant, spec, keep, out, 0, n_blocks)
        return
    chunk = max(1, min(CHUNK_BLOCKS, n_blocks // (4 * threads)))
    starts = range(0, n_blocks, chunk)
    with ThreadPoolExecutor(threads) as pool:
        for _ in pool.map(
            lambda lo: kernel(law, plant, spec, keep, out, lo, min(lo + chunk, n_blocks)), starts
        ):
            pass


#: Packed-double arithmetic instructions, and the doubles each register class holds.
_PACKED = re.compile(r"\bv(?:add|sub|mul|div|sqrt|min|max|fmadd\w*|fmsub\w*)pd\s[^\n]*%([xyz])mm")
_WIDTH = {"x": 2, "y": 4, "z": 8}


def vector_width(asm: str | None = None, least: int = 32) -> int:
    """Doubles per instruction of the kernel's vector loops, read from the machine code of
    :func:`run_block` (or ``asm``): the widest register class (xmm 2,
    ymm 4, zmm 8) that at least ``least`` packed-double arithmetic instructions use, 1 if
    none.  numba shows the code of a function compiled in this process only, not of a cache
    load: 0 then."""
    if asm is None:
        sigs = run_block.signatures
        if not sigs or getattr(run_block, "_cache_hits", {}).get(sigs[0], 0):
            return 0
        asm = run_block.inspect_asm(sigs[0])
    counts = {w: 0 for w in _WIDTH}
    for reg in _PACKED.findall(asm):
        counts[reg] += 1
    wide = [_WIDTH[w] for w, c in counts.items() if c >= least]
    return max(wide, default=1)


def _outputs(
    steps: int, runs: int, keep: int, physical: bool = False, estimating: bool = False
) -> Outputs:
    N, n = steps, runs
    N_p, n_p, keep_p = (N, n, keep) if physical else (0, 0, 0)  # the traction plant's
    N_e, n_e, keep_e = (N, n, keep) if estimating else (0, 0, 0)  # a slip estimator's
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
        slip=np.empty((N_p, keep_p, 2)),
        lateral_skid=np.empty((N_p, keep_p)),
        physics=np.empty((n_p, 2)),
        slip_bound=np.empty((N_e, keep_e, 2)),
        estimator=np.empty((n_e, est.N_SUMS)),
    )


def ready(law: KernelLaw, plant: KernelScenario, spec: MetricSpec, keep: int, out: Outputs) -> None:
    """Make the kernel ready for these arguments, untimed: compile it for their types (or load
    it from the disk cache), then run it once on one run and one step of the same types, which
    pays what a first call costs besides (~10 ms after a cache load).

    Raises :class:`~slipbench.errors.KernelCacheError` when numba's disk cache of the kernel
    (or of a function it calls) cannot be read; nothing has run then."""
    compiler.compile_guarded(kernel, signature((law, plant, spec, keep, out)))
    one = plant._replace(
        ref_poses=plant.ref_poses[:2],
        ref_wheels=plant.ref_wheels[:1],
        slip=plant.slip[:1, :1],
        z=plant.z[:1, :1],
        runs=1,
    )
    estimating = plant.estimator != est.NONE
    kernel(
        law, one, spec, min(keep, 1), _outputs(1, 1, min(keep, 1), plant.traction, estimating), 0, 1
    )


def plant_fields(pl, sc) -> dict:
    """The :class:`KernelScenario` fields of the imperfections ``pl``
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


def physics_fields(sc) -> dict:
    """The :class:`KernelScenario` fields of the traction plant of scenario ``sc`` (its
    ``physics``), zeros on the kinematic plant; typed as the kernel is compiled for."""
    phys = sc.physics
    if phys is None or phys.kind != "traction":
        none = np.zeros(0)
        return {
            "traction": False,
            "mass": 0.0,
            "load": 0.0,
            "motor_force": np.zeros(2),
            "friction": 0.0,
            "rolling": 0.0,
            "patches": np.zeros((0, 4)),
            "patch_friction": none,
            "patch_rolling": none.copy(),
        }
    pl = sc.plant
    grip = Traction.of(phys, pl.wheel_base(sc.wheel_base), pl.wheel_scale())
    floor = grip.terrain
    return {
        "traction": True,
        "mass": float(grip.mass),
        "load": float(grip.load),
        "motor_force": np.array(grip.motor_force, dtype=float),
        "friction": float(floor.friction),
        "rolling": float(floor.rolling_resistance),
        "patches": np.ascontiguousarray(floor.patches, dtype=float).reshape(-1, 4),
        "patch_friction": np.ascontiguousarray(floor.patch_friction, dtype=float),
        "patch_rolling": np.ascontiguousarray(floor.patch_rolling_resistance, dtype=float),
    }


def arguments(
    law: KernelLaw,
    sc,
    slip_true: NDArray,
    z: NDArray | None,
    pose0: NDArray,
    spec: MetricSpec,
    keep: int,
    runs: int,
    seed: int,
    first: int = 0,
    sensing: dict | None = None,
) -> tuple[KernelLaw, KernelScenario, MetricSpec, int, Outputs]:
    """The kernel's arguments ``(law, plant, spec, keep, out)`` (the outputs allocated) for
    ``runs`` runs of scenario ``sc``; their numba types are the specialisation of the law's
    and the plant's classes.

    ``sensing``: the :class:`KernelScenario` fields of the scenario's slip estimator and sensors
    (:func:`slipbench.closedloop.estimators.sensing.kernel_fields`); default none (the
    oracle, :func:`~slipbench.closedloop.engine.estimating.none_fields`).

    ``z`` (N, n, 7) noise (run-major memory is read without a copy), or None: the kernel
    computes the counter-based normals of runs ``first ..`` of ``seed`` itself; traces are
    kept for the first ``keep`` runs, the streamed sums for all of them.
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
    physics = physics_fields(sc)
    plant = (TractionScenario if physics["traction"] else KernelScenario)(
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
        **physics,
        **(est.none_fields(N) if sensing is None else sensing),
    )
    estimating = plant.estimator != est.NONE
    out = _outputs(N, n, keep, plant.traction, estimating)
    return law, plant, MetricSpec.of(*spec), keep, out


def run_kernel(
    args: tuple[KernelLaw, KernelScenario, MetricSpec, int, Outputs],
) -> tuple[Outputs, float]:
    """Advance the runs of ``args`` (:func:`arguments`) with the compiled kernel.

    Returns the outputs and the wall time [s] of the loop alone (the kernel's compile or cache
    load is done before it).
    """
    ready(*args)
    t0 = time.perf_counter()
    launch(*args)
    return args[-1], time.perf_counter() - t0


def example_arguments(
    law: str | None = None, traction: bool = False
) -> tuple[KernelLaw, KernelScenario, MetricSpec, int, Outputs]:
    """Arguments of one run and one step, of the types every scenario of that plant and every
    controller of that kernel law give the kernel (what a compile for the cache needs; tests
    hold the types together): the law ``law`` (default the first registered), on the traction
    plant's :class:`TractionScenario` when ``traction`` (its values are the kinematic plant's:
    the types are what matters)."""
    from slipbench.closedloop.scenario import Scenario

    sc = Scenario(
        t=np.zeros(1),
        ref_wheels=np.ones((1, 2)),
        ref_poses=np.zeros((2, 3)),
        slip=np.zeros((1, 2)),
        slip_kind="constant",
        slip_params={},
        slip_bounds=np.array([0.0, 0.5]),
        sample_time=0.1,
        wheel_base=0.5,
        max_wheel_speed=2.0,
        initial_error=np.zeros(3),
        position_std=0.0,
        heading_std=0.0,
        slip_std=0.0,
        divergence_limit=5.0,
    )
    spec = sc.metric_spec(np.eye(3), np.ones(3))
    kernel_law = KernelLaw.example() if law is None else KernelLaw.of(law)
    args = arguments(kernel_law, sc, sc.slip, None, np.zeros(3), spec, 1, 1, 0)
    if not traction:
        return args
    return (args[0], TractionScenario(*args[1]), *args[2:])


def every_example() -> list[tuple[KernelLaw, KernelScenario, MetricSpec, int, Outputs]]:
    """:func:`example_arguments` of every kernel specialisation: every registered law on each
    plant (what the background compile fills the cache with)."""
    return [example_arguments(name, grip) for name in laws.kinds() for grip in (False, True)]


def signature(args: tuple | None = None) -> tuple:
    """The numba signature the kernel is compiled for, of ``args`` (default
    :func:`example_arguments`) and the block range of :func:`kernel`."""
    args = example_arguments() if args is None else args
    return (*(typeof(a) for a in args), types.int64, types.int64)


def signatures() -> list[tuple]:
    """The signature of every kernel specialisation (:func:`every_example`)."""
    return [signature(args) for args in every_example()]


def is_cached(sig: tuple | None = None) -> bool:
    """Whether the kernel for ``sig`` (default: every one of :func:`signatures`) is ready
    without compiling: compiled in this process, or in numba's disk cache.

    Reads numba's index of the kernel (no compile, no load of the machine code; a few ms):
    the index holds the sources' stamp (:func:`~slipbench.closedloop.engine.compiler.stamp`),
    so after an edit of a source or a change of the kernel laws it names nothing and the
    answer is False, as numba would then compile; the entry must name a data file that exists.
    False when this process has no disk cache
    (:func:`~slipbench.closedloop.engine.compiler.problem`).  numba's private cache API; a
    failure to reach it answers False (the caller then treats the kernel as not compiled), while an
    index that is there but cannot be read raises :class:`~slipbench.errors.KernelCacheError`.
    """
    if sig is None:
        return all(is_cached(one) for one in signatures())
    if tuple(sig) in kernel.overloads:
        return True
    if compiler.problem() is not None:
        return False
    try:
        cache = kernel._cache
        key = cache._index_key(sig, kernel.targetctx.codegen())
        load_index = cache._cache_file._load_index
    except Exception:  # numba's internals moved: say "not cached"
        return False
    try:
        name = load_index().get(key)
    except Exception as exc:  # a truncated or garbage index
        raise compiler.unreadable(cache.cache_path, exc) from exc
    return name is not None and os.path.isfile(os.path.join(cache.cache_path, name))


# every kernel law and every helper above, registered and handed to numba before a compile
compiler.prepare()
