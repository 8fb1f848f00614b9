"""Adversarial slip estimates: the bounded estimate error that pushes the error out of E(P).

The robust certificate (``design.slip_estimate_error``) is about a *bounded* slip-estimate error
``|i_est - i| <= delta`` and the invariance of the ellipsoid E(P) = {e : e'Pe <= 1}. Gaussian
noise rarely tries the worst case; this module does. At every step and for every run,
:func:`worst_estimate` tries the four sign patterns of the error (each wheel ``+delta`` or
``-delta``, then clipped into the design box as the simulator clips) and keeps the one that
makes ``V(e+) = e+' P e+`` largest one step ahead; :func:`run_adversarial` closes the loop with
it.

It is a one-step greedy adversary over the corners of the error box (the law depends on the
estimate nonlinearly, through the gain scheduling and the division by 1 - i_est, so the corners
are a heuristic, not a proof of the worst case), on the simulator's nonlinear plant (3) (exact
zero-order hold, saturation to [0, v^M]) with the pose measured exactly: what it exercises is
the estimate error alone.  The controllers must be memoryless (every law of
:mod:`slipbench.closedloop.controllers` is: a call depends on its arguments only), since each
step calls the law once per sign pattern.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.controllers.base import Controller
from slipbench.closedloop.simulate import Scenario
from slipbench.closedloop.traces import within_limit
from slipbench.design import model

__all__ = ["SIGNS", "AdversarialRuns", "boundary_points", "run_adversarial", "worst_estimate"]

#: The sign patterns of the estimate error (right wheel, left wheel) the adversary tries.
SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])


def _level(P: NDArray, e: NDArray) -> NDArray:
    return np.einsum("...i,ij,...j->...", e, P, e)


def worst_estimate(
    sc: Scenario,
    controller: Controller,
    P: NDArray,
    k: int,
    pose: NDArray,
    slip: NDArray,
    bound: float,
) -> tuple[NDArray, NDArray]:
    """The slip estimates of step ``k`` that maximise ``V(e_{k+1})``, batched over runs.

    Parameters
    ----------
    sc : Scenario
        Reference, design slip box, v^M, b and T_m (its noise settings are not used).
    controller : Controller
        A memoryless batched law.
    P : (3, 3) array
        The ellipsoid of the design.
    k : int
        The step (the reference of samples ``k`` and ``k + 1`` is used).
    pose : (n, 3) array
        True poses at sample ``k`` [m, m, rad] (measured exactly).
    slip : (n, 2) array
        True slips of step ``k`` [-].
    bound : float
        ``delta``: the estimate error is ``+delta`` or ``-delta`` on each wheel [-], then the
        estimate is clipped into the design box.

    Returns
    -------
    est : (n, 2) array
        The chosen estimates (after the design-box clip).
    level : (n,) array
        ``V(e_{k+1})`` they give (NaN runs: NaN).
    """
    P = np.asarray(P, dtype=float)
    pose = np.asarray(pose, dtype=float)
    slip = np.asarray(slip, dtype=float)
    lo, hi = sc.slip_bounds
    e = model.tracking_error(sc.ref_poses[k], pose)
    tried = np.clip(slip[None, :, :] + float(bound) * SIGNS[:, None, :], lo, hi)  # (4, n, 2)
    levels = np.empty((len(SIGNS), pose.shape[0]))
    for s, est in enumerate(tried):
        cmd = controller(e, sc.ref_wheels[k], est)
        applied = np.clip(cmd.wheels, 0.0, sc.max_wheel_speed)
        nxt = model.zoh_step(pose, applied, slip, sc.wheel_base, sc.sample_time)
        levels[s] = _level(P, model.tracking_error(sc.ref_poses[k + 1], nxt))
    # a NaN (the law or the plant broke down) is the worst an adversary can do
    pick = np.argmax(np.where(np.isnan(levels), np.inf, levels), axis=0)
    runs = np.arange(pose.shape[0])
    return tried[pick, runs], levels[pick, runs]


@dataclass(frozen=True, eq=False)
class AdversarialRuns:
    """Closed loops under :func:`worst_estimate`.

    Attributes
    ----------
    e_true : (N + 1, n, 3) array
        True tracking error (6); NaN after a run's stop (as in
        :class:`~slipbench.closedloop.traces.Traces`).
    level : (N + 1, n) array
        ``e'Pe`` of ``e_true``.
    slip_est : (N, n, 2) array
        The estimates the law got.
    diverged_at : (n,) int array
        The sample that left the divergence limit, ``N + 1`` for runs that finished.
    """

    e_true: NDArray
    level: NDArray
    slip_est: NDArray
    diverged_at: NDArray

    @property
    def started_inside(self) -> NDArray:
        """(n,) bool: ``e(0)' P e(0) <= 1``."""
        return self.level[0] <= 1.0

    @property
    def left(self) -> NDArray:
        """(n,) bool: started inside E(P) and a later sample up to the stop is outside it or
        not finite (the rule of ``ellipsoid_exit_fraction``)."""
        N = self.level.shape[0] - 1
        live = np.arange(N + 1)[:, None] <= self.diverged_at[None, :]
        outside = ~(self.level <= 1.0)  # NaN: outside
        return self.started_inside & (live[1:] & outside[1:]).any(axis=0)


def boundary_points(P: NDArray, directions: NDArray, scale: float = 1.0) -> NDArray:
    """``scale`` times the points of the boundary of E(P) along ``directions`` (m, 3): each
    ``d / sqrt(d'Pd)``, so ``e'Pe = scale^2``."""
    d = np.asarray(directions, dtype=float)
    return float(scale) * d / np.sqrt(_level(np.asarray(P, dtype=float), d))[:, None]


def run_adversarial(
    sc: Scenario,
    controller: Controller,
    P: NDArray,
    bound: float,
    initial_error: NDArray,
    *,
    slip: NDArray | None = None,
    steps: int | None = None,
) -> AdversarialRuns:
    """Close the loop of ``controller`` with :func:`worst_estimate` at every step.

    Parameters
    ----------
    sc : Scenario
        Reference, slip box, v^M, b, T_m and the divergence limit.
    controller : Controller
        A memoryless batched law.
    P : (3, 3) array
        The ellipsoid the adversary pushes out of.
    bound : float
        ``delta`` [-].
    initial_error : (n, 3) array
        ``e(0)`` of each run [m, m, rad].
    slip : (N, 2) or (N, n, 2) array, optional
        True slip (default: the scenario's deterministic slip).
    steps : int, optional
        Steps to run (default: the whole scenario).

    Returns
    -------
    AdversarialRuns
    """
    e0 = np.atleast_2d(np.asarray(initial_error, dtype=float))
    n = e0.shape[0]
    N = sc.steps if steps is None else min(int(steps), sc.steps)
    true = sc.slip if slip is None else np.asarray(slip, dtype=float)
    if true is None:
        msg = "run_adversarial: the scenario's slip is drawn per run; pass slip="
        raise ValueError(msg)
    true = np.broadcast_to(true[:, None, :] if true.ndim == 2 else true, (true.shape[0], n, 2))
    if true.shape[0] < N:
        msg = f"run_adversarial: slip has {true.shape[0]} steps, {N} needed"
        raise ValueError(msg)
    P = np.asarray(P, dtype=float)
    limit = float(sc.divergence_limit)
    ref0 = sc.ref_poses[0]
    theta = ref0[2] - e0[:, 2]
    c, s = np.cos(theta), np.sin(theta)
    pose = np.column_stack(
        [ref0[0] - (c * e0[:, 0] - s * e0[:, 1]), ref0[1] - (s * e0[:, 0] + c * e0[:, 1]), theta]
    )
    e_true = np.full((N + 1, n, 3), np.nan)
    slip_est = np.full((N, n, 2), np.nan)
    diverged_at = np.full(n, N + 1, dtype=np.int64)
    e_true[0] = model.tracking_error(ref0, pose)
    alive = within_limit(*e_true[0].T, limit)
    diverged_at[~alive] = 0
    for k in range(N):
        if not alive.any():
            break
        idx = np.flatnonzero(alive)
        est, _ = worst_estimate(sc, controller, P, k, pose[idx], true[k, idx], bound)
        cmd = controller(model.tracking_error(sc.ref_poses[k], pose[idx]), sc.ref_wheels[k], est)
        applied = np.clip(cmd.wheels, 0.0, sc.max_wheel_speed)
        pose[idx] = model.zoh_step(pose[idx], applied, true[k, idx], sc.wheel_base, sc.sample_time)
        slip_est[k, idx] = est
        e_true[k + 1, idx] = model.tracking_error(sc.ref_poses[k + 1], pose[idx])
        out = ~within_limit(*e_true[k + 1, idx].T, limit)
        diverged_at[idx[out]] = k + 1
        alive[idx[out]] = False
    with np.errstate(invalid="ignore", over="ignore"):
        level = _level(P, e_true)
    return AdversarialRuns(e_true, level, slip_est, diverged_at)
