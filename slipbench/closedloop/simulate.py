"""The batched closed loop: slip plant, noisy measurements, any controller, many runs at once.

One Python loop runs over time; every step advances all Monte Carlo runs with numpy.  Each
standard normal of run ``i`` is a pure function of (seed, i, sample, channel)
(:mod:`slipbench.closedloop.engine.noise`, Philox4x32-10), so a run's trace depends neither on
how many runs there are nor on the chunk, thread or engine that simulates it: the numpy loop
draws them with :func:`run_noise`, the compiled kernel computes the same numbers in its loop.
All controllers see the same noise for the same run (common random numbers), so differences
between controllers are not sampling noise.

Per step ``k`` (time ``t_k = k T_m``):

1. measure: ``pose_meas = pose + noise``; ``e = (6)(pose_ref_k, pose_meas)``;
2. estimate slip: ``i_est = clip(i_true + clip(noise, -bound, bound), design box)`` (the
   design-box clips are counted; ``bound`` is ``simulation.noise.slip_error_bound``, infinite
   when unset, and then the first clip leaves every number as it was); on the traction plant
   ``i_true`` is the slip measured over sample ``k - 1`` (0 at ``k = 0``): what an oracle
   sensor could know at ``t_k``.  With a slip estimator (``Scenario.estimator``:
   ``simulation.estimator: ekf | interval``) ``i_est`` is instead the clipped estimate of the
   slip of sample ``k - 1`` from the robot's own sensors, and ``Traces.slip_bound`` its bound
   (:mod:`slipbench.closedloop.estimators.sensing`); after step 4 the sensors measure the
   true motion over sample ``k`` (the rim speeds, the ground speed and the yaw rate of the
   kinematic or traction plant) and the estimator steps, for sample ``k + 1``.  The compiled
   kernel runs the same sensors and estimators, run by run
   (:mod:`slipbench.closedloop.engine.estimating`);
3. command: ``controller(e, ref_k, i_est)`` (commands outside ``[0, v^M]`` are counted);
4. the plant (:mod:`slipbench.closedloop.plant`): delay, ramp, saturation to ``[0, v^M]``,
   radius scale, motor lag, and (3) integrated with the true slip and the plant's wheel base.
   With the default :class:`~slipbench.closedloop.plant.PlantModel` (the ideal plant) this is
   the saturation and one exact arc of (3) over ``T_m``, as in the paper.  On the traction
   plant (``Scenario.physics`` of kind ``traction``) the rim speeds after the lag drive the
   traction-limited body of :mod:`slipbench.closedloop.plants.traction` instead of (3): the
   slip and the sideways skid are measured (``Traces.slip``, ``Traces.lateral_skid``,
   ``Traces.slip_outside``) and the slip process is not used.

A run whose true error norm exceeds ``divergence_limit`` or becomes non-finite is stopped
(marked diverged; the sample that crossed the limit is kept, everything after it is NaN); the
other runs go on.

A scenario of the MuJoCo plant (``scenario.physics.kind == "mujoco"``) runs the loop of
:mod:`slipbench.closedloop.plants.mujoco` instead, on the same noise, reference and initial
pose; the compiled kernel is not used for it.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop import trajectories
from slipbench.closedloop.controllers.base import Controller
from slipbench.closedloop.estimators import sensing
from slipbench.closedloop.plant import advance, sample_mean
from slipbench.closedloop.plants import traction as traction_plant
from slipbench.closedloop.scenario import Scenario
from slipbench.closedloop.sensors import sensor_noise
from slipbench.closedloop.traces import MetricSpec, RunSums, Traces, first_runs, within_limit
from slipbench.design import model

__all__ = [
    "NOISE_COLUMNS",
    "Scenario",
    "initial_pose",
    "run_noise",
    "simulate",
]

#: Columns of the per-run standard normal draws, in this fixed order.
NOISE_COLUMNS = ("x", "y", "theta", "slip_r", "slip_l", "walk_r", "walk_l")


def run_noise(seed: int, runs: int, steps: int, first: int = 0) -> NDArray:
    """Standard normal draws per step, run and :data:`NOISE_COLUMNS`; shape (steps, runs, 7).

    The runs drawn are ``first .. first + runs - 1``; each number is
    :func:`~slipbench.closedloop.engine.noise.normals` of (seed, run, sample, channel), so it
    depends neither on ``runs`` nor on which chunk draws it.  The result is a time-major
    *view* of run-major memory; large draws are split between two threads (numpy releases the
    GIL in its array operations).
    """
    from slipbench.closedloop.engine.noise import normals

    channels = len(NOISE_COLUMNS)
    threads = min(2, os.cpu_count() or 1) if runs * steps >= 100_000 else 1
    if threads == 1:
        return normals(seed, runs, steps, first, channels)
    from concurrent.futures import ThreadPoolExecutor

    draws = np.empty((runs, steps, channels))
    cut = runs // 2

    def fill(lo_hi: tuple[int, int]) -> None:
        lo, hi = lo_hi
        draws[lo:hi] = normals(seed, hi - lo, steps, first + lo, channels).transpose(1, 0, 2)

    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(fill, [(0, cut), (cut, runs)]))
    return draws.transpose(1, 0, 2)


def initial_pose(ref_pose0: NDArray, e0: NDArray) -> NDArray:
    """The pose whose error (6) with respect to ``ref_pose0`` is ``e0``."""
    theta = ref_pose0[2] - e0[2]
    c, s = np.cos(theta), np.sin(theta)
    return np.array(
        [ref_pose0[0] - (c * e0[0] - s * e0[1]), ref_pose0[1] - (s * e0[0] + c * e0[1]), theta]
    )


def simulate(
    scenario: Scenario,
    controller: Controller,
    runs: int,
    seed: int,
    *,
    noise: NDArray | None = None,
    on_step: Callable[[int], None] | None = None,
    keep: int | None = None,
    metric_spec: MetricSpec | None = None,
    first: int = 0,
    engine: str | None = None,
    job_steps: int | None = None,
) -> Traces:
    """Run ``runs`` closed loops of ``controller`` on ``scenario`` at once.

    Parameters
    ----------
    scenario : Scenario
        From :func:`build_scenario`.
    controller : Controller
        A batched law (:mod:`slipbench.closedloop.controllers`).
    runs, seed : int
        Batch size and root seed.
    noise : (N, runs, 7) array, optional
        Noise to use instead of :func:`run_noise` of ``seed`` (e.g. with injected faults);
        without it the numpy loop draws :func:`run_noise` and the compiled kernel computes the
        same numbers in its loop (no noise array).
    on_step : callable, optional
        Called with the step index after each step (progress display).
    keep : int, optional
        Keep the traces of the first ``keep`` runs only (default: all); the metrics of every run
        come from the streamed sums, so ``metric_spec`` is then required.
    metric_spec : MetricSpec, optional
        Stream the per-run sums of :mod:`slipbench.closedloop.metrics` into ``Traces.sums``
        (:meth:`Scenario.metric_spec`: the design's P and state box; its v^M, T and
        divergence limit must be the scenario's).
    first : int
        The index of the first run: the runs are ``first .. first + runs - 1`` of ``seed``
        (a chunk of a larger Monte Carlo), ignored when ``noise`` is given.
    engine : {"compiled", "numpy"}, optional
        The engine asked for (default: ``scenario.engine``, the config's
        ``simulation.engine``); :func:`~slipbench.closedloop.engine.policy.resolve` decides
        (the kernel only for a controller it can run, and as the first-run policy says);
        ``Traces.engine`` says which ran.  The MuJoCo plant runs its own loop either way.
    job_steps : int, optional
        The robot-steps of the whole job this simulation is part of (runs x steps x
        controllers of a compare), what the first-run policy decides by; default
        ``runs`` x steps.

    Returns
    -------
    Traces
    """
    sc = scenario
    N, n, b, T = sc.steps, int(runs), sc.wheel_base, sc.sample_time
    z = noise
    if z is not None and z.shape != (N, n, len(NOISE_COLUMNS)):
        msg = f"noise must have shape {(N, n, len(NOISE_COLUMNS))}, found {z.shape}"
        raise ValueError(msg)
    if keep is not None and keep < n and metric_spec is None:
        msg = "simulate: keep < runs needs metric_spec=MetricSpec to score the runs not kept"
        raise ValueError(msg)
    if metric_spec is not None:
        own = sc.metric_spec(metric_spec.P, metric_spec.error_max)
        if own[2:5] != tuple(metric_spec[2:5]):
            msg = f"simulate: metric_spec {metric_spec[2:5]} differs from the scenario's {own[2:5]}"
            raise ValueError(msg)
    keep = n if keep is None else max(0, min(int(keep), n))
    if sc.physics is not None and sc.physics.kind == "mujoco":  # MuJoCo's loop, no kernel
        from slipbench.closedloop.plants import mujoco as mujoco_plant

        z = noise if noise is not None else run_noise(seed, n, N, first)
        pose0 = initial_pose(sc.ref_poses[0], sc.initial_error)
        return mujoco_plant.closed_loop(
            sc,
            controller,
            z,
            pose0,
            seed,
            on_step=on_step,
            keep=keep,
            metric_spec=metric_spec,
            first=first,
        )
    lo, hi = sc.slip_bounds
    bound = float(sc.slip_error_bound)
    ctrl_s = 0.0
    from slipbench.closedloop.engine.policy import resolve

    law = _kernel_law(controller)
    size = n * N if job_steps is None else int(job_steps)
    if resolve(engine, sc.engine, law, size) == "numpy":
        law = None
    if z is None and law is None:
        z = run_noise(seed, n, N, first)
    grips = sc.physics is not None and sc.physics.kind == "traction"
    if grips:  # measured in the loop; the kernel is given a stand-in it does not read
        slip_true = np.zeros((N, 1, 2))
    elif sc.slip is not None:
        slip_true = np.broadcast_to(sc.slip[:, None, :], (N, n, 2))
    else:  # the walk's normals: the kernel computes the others itself
        walk = z[..., 5:7] if z is not None else run_noise(seed, n, N, first)[..., 5:7]
        slip_true = trajectories.slip_profile(
            sc.slip_kind, sc.slip_params, sc.t, sc.slip_bounds, walk
        )
    pos_std = np.array([sc.position_std, sc.position_std, sc.heading_std])

    if law is not None:
        from slipbench.errors import KernelCacheError

        try:
            return _compiled(
                sc, law, controller, n, seed, first, z, slip_true, on_step, keep, metric_spec
            )
        except KernelCacheError as exc:  # a damaged kernel cache: numpy, for the whole process
            from slipbench.closedloop.engine.policy import cache_unreadable

            cache_unreadable(exc)
            if z is None:
                z = run_noise(seed, n, N, first)

    pose = np.empty((N + 1, n, 3))
    e_true = np.empty((N + 1, n, 3))
    e_meas = np.empty((N, n, 3))
    slip_est_all = np.empty((N, n, 2))
    u_all = np.empty((N, n, 2))
    cmd_all = np.empty((N, n, 2))
    wheels_all = np.empty((N, n, 2))
    motor_all = np.empty((N, n, 2))
    extra = ()  # the traction plant's and the estimator's own traces
    if grips:
        slip_true = np.empty((N, n, 2))  # the measured slip
        skid_all = np.empty((N, n))
        extra = (slip_true, skid_all)
    estimating = sc.estimator is not None
    if estimating:
        bound_all = np.empty((N, n, 2))
        extra = (*extra, bound_all)
        sensed = sensing.start(sc.estimator, sc.sensors, n)
    clipped = np.zeros(n, dtype=np.int64)
    diverged_at = np.full(n, N + 1, dtype=np.int64)  # N + 1: never
    alive = np.ones(n, dtype=bool)
    limit = float(sc.divergence_limit)

    def stop_diverged(k: int, e_k: NDArray) -> bool:
        """Mark the live runs whose true error at sample k left the limit; True if any did."""
        bad = ~within_limit(e_k[:, 0], e_k[:, 1], e_k[:, 2], limit) & alive
        if bad.any():
            diverged_at[bad] = k
            alive[bad] = False
            return True
        return False

    pl = sc.plant
    delay, ramp, substeps = pl.input_delay, pl.ramp(T), pl.substeps
    lag = pl.lag(T) if pl.lags else None
    scale = pl.wheel_scale()
    b_plant = pl.wheel_base(b)
    vmax = sc.max_wheel_speed
    # the speeds "applied" before sample 0 and the rim speeds at t_0 (used by ramp and lag)
    prev = np.broadcast_to(np.clip(sc.ref_wheels[0], 0.0, vmax), (n, 2))
    motor = np.broadcast_to(pl.initial_motor(sc.ref_wheels[0], vmax), (n, 2))
    pose[0] = initial_pose(sc.ref_poses[0], sc.initial_error)
    e_true[0] = model.tracking_error(sc.ref_poses[0], pose[0])
    if grips:
        floor = traction_plant.Traction.of(sc.physics, b_plant, scale)
        state = traction_plant.start(pose[0, 0], motor[0], n)
        last_slip = np.zeros((n, 2))  # measured over the previous sample: 0 before sample 0
    all_alive = not stop_diverged(0, e_true[0])
    for k in range(N):
        p = pose[k]
        zk = z[k]
        e = model.tracking_error(sc.ref_poses[k], p + pos_std * zk[:, 0:3])
        if estimating:  # the estimate of sample k - 1's slip, and its bound on sample k's
            raw, bound_all[k] = sensed.estimate, sensed.bound
        else:
            known = last_slip if grips else slip_true[k]
            raw = known + np.clip(sc.slip_std * zk[:, 3:5], -bound, bound)
        est = np.clip(raw, lo, hi)
        outside = est != raw
        clipped += outside[:, 0]
        clipped += outside[:, 1]
        t0 = time.perf_counter()
        cmd = controller(e, sc.ref_wheels[k], est)
        ctrl_s += time.perf_counter() - t0
        cmd_all[k] = cmd.wheels
        if delay == 0:
            wanted = cmd.wheels
        elif k >= delay:
            wanted = cmd_all[k - delay]
        else:
            wanted = np.broadcast_to(sc.ref_wheels[k], (n, 2))
        if ramp < math.inf:
            wanted = np.clip(wanted, prev - ramp, prev + ramp)
        applied = np.clip(wanted, 0.0, vmax)
        prev = applied
        if grips:
            state = state._replace(pose=p)  # the trace's pose: NaN once a run stopped
            moved = traction_plant.advance_sample(floor, state, applied * scale, T, substeps, lag)
            state, last_slip, skid_all[k] = moved.state, moved.slip, moved.skid
            nxt, motor, slip_true[k] = state.pose, state.motor, last_slip
            if estimating:
                truth = sensing.wheel_motion(
                    moved.rim_distance, moved.ground_distance, nxt[:, 2] - p[:, 2], T, scale
                )
        else:
            if estimating:  # the rim speeds over the sample, before the lag moves on
                rims = sample_mean(applied * scale, motor, lag, substeps)
                truth = sensing.kinematic_motion(rims, slip_true[k], b_plant, scale)
            nxt, motor = advance(p, applied * scale, motor, slip_true[k], b_plant, T, substeps, lag)
        if estimating:  # the sensors measure sample k; the estimate serves sample k + 1
            noise_k = sensor_noise(seed, k, n, first)
            sensed = sensing.advance(sc.estimator, sc.sensors, sensed, k, *truth, noise_k)
        e_next = model.tracking_error(sc.ref_poses[k + 1], nxt)

        e_meas[k], slip_est_all[k], u_all[k], wheels_all[k], motor_all[k] = (
            e,
            est,
            cmd.u,
            applied,
            motor,
        )
        pose[k + 1], e_true[k + 1] = nxt, e_next
        if not all_alive:  # runs stopped at sample <= k did nothing from then on
            dead = diverged_at <= k
            for arr in (e_meas, slip_est_all, u_all, cmd_all, wheels_all, motor_all, *extra):
                arr[k, dead] = np.nan
            pose[k + 1, dead] = np.nan
            e_true[k + 1, dead] = np.nan
            clipped[dead] -= outside[dead].sum(axis=1)
        # a run is stopped after the sample that left the limit, which is kept in the trace
        if stop_diverged(k + 1, e_next):
            all_alive = False
        if on_step is not None:
            on_step(k)
    traces = sc.traces(
        controller,
        seed,
        "numpy",
        pose=pose,
        e_true=e_true,
        e_meas=e_meas,
        slip=slip_true,
        slip_est=slip_est_all,
        u=u_all,
        cmd=cmd_all,
        wheels=wheels_all,
        motor=motor_all,
        slip_clipped=clipped,
        diverged_at=diverged_at,
        controller_s=ctrl_s,
        lateral_skid=skid_all if grips else None,
        slip_outside=outside_range(slip_true, lo, hi) if grips else None,
        slip_bound=bound_all if estimating else None,
    )
    if metric_spec is not None:
        from slipbench.closedloop.metrics import trace_sums

        traces = replace(traces, sums=trace_sums(traces, metric_spec))
    return traces if keep == n else first_runs(traces, keep)


def outside_range(slip: NDArray, lo: float, hi: float) -> NDArray:
    """(step, wheel) slips of ``slip`` (N, n, 2) outside ``[lo, hi]`` per run, (n,) int;
    NaN (a stopped run) is not counted."""
    return ((slip < lo) | (slip > hi)).sum(axis=(0, 2)).astype(np.int64)


def _kernel_law(controller):
    """The controller's :class:`~slipbench.closedloop.engine.laws.KernelLaw`, or None when the
    compiled kernel cannot run it (no ``kernel_law()``, or it returns None)."""
    describe = getattr(controller, "kernel_law", None)
    return describe() if describe is not None else None


def _compiled(
    sc, law, controller, n, seed, first, z, slip_true, on_step, keep, metric_spec
) -> Traces:
    """The kernel's traces (noise from ``z``, or computed in the kernel when it is None)."""
    from slipbench.closedloop.engine import kernel

    slip = sc.slip[:, None, :] if sc.slip is not None else slip_true  # no copy per run
    spec = sc.metric_spec(np.zeros((3, 3)), np.zeros(3)) if metric_spec is None else metric_spec
    pose0 = initial_pose(sc.ref_poses[0], sc.initial_error)
    estimating = sc.estimator is not None
    fields = sensing.kernel_fields(sc.estimator, sc.sensors, sc.steps) if estimating else None
    args = kernel.arguments(law, sc, slip, z, pose0, spec, keep, n, seed, first, fields)
    out, elapsed = kernel.run_kernel(args)
    if on_step is not None:
        for k in range(sc.steps):
            on_step(k)
    N = sc.steps
    grips = sc.physics is not None and sc.physics.kind == "traction"
    physics = out.physics if grips else None
    return sc.traces(
        controller,
        seed,
        "compiled",
        pose=out.pose,
        e_true=out.e_true,
        e_meas=out.e_meas,
        slip=out.slip if grips else slip_true[:, :keep],
        slip_est=out.slip_est,
        u=out.u,
        cmd=out.cmd,
        wheels=out.wheels,
        motor=out.motor,
        slip_clipped=out.clipped[:keep],
        diverged_at=out.diverged_at[:keep],
        controller_s=elapsed,  # the compiled loop alone (plant included), not the law alone
        sums=None
        if metric_spec is None
        else RunSums(
            out.sums,
            out.clipped,
            out.diverged_at,
            N,
            physics,
            out.estimator if estimating else None,
        ),
        lateral_skid=out.lateral_skid if grips else None,
        slip_outside=None if physics is None else physics[:keep, 0].astype(np.int64),
        slip_bound=out.slip_bound if estimating else None,
    )
