"""The scenario of a closed loop: everything it needs but the controller, as arrays.

Its own module so that the kernel and the simulator both read it without importing each other
(:mod:`slipbench.closedloop.simulate` re-exports it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.estimators.ekf import EkfParams
from slipbench.closedloop.estimators.interval import IntervalParams
from slipbench.closedloop.plant import PlantModel
from slipbench.closedloop.plants.body import Physics
from slipbench.closedloop.sensors import Sensors
from slipbench.closedloop.traces import MetricSpec, Traces

__all__ = ["Scenario"]


@dataclass(frozen=True, eq=False)
class Scenario:
    """Everything the closed loop needs but the controller, as arrays.

    Attributes
    ----------
    t : (N,) array
        Sample times [s].
    ref_wheels : (N, 2) array
        Reference wheel speeds [m/s].
    ref_poses : (N + 1, 3) array
        Reference poses at ``t_0 .. t_N`` [m, m, rad].
    slip : (N, 2) array or None
        Deterministic true slip; None when it is drawn per run (random walk).
    slip_kind, slip_params
        The slip process (a key of :data:`~slipbench.closedloop.trajectories.SLIP_KINDS`) and
        its parameters, for processes drawn per run.
    slip_bounds : (2,) array
        Design slip range [-]; the estimate is clipped into it.
    sample_time, wheel_base, max_wheel_speed : float
        T_m [s], b [m], v^M [m/s].
    initial_error : (3,) array
        e(0) [m, m, rad].
    position_std, heading_std, slip_std : float
        Measurement noise [m], [rad], [-].
    divergence_limit : float
        A run whose error norm exceeds this is stopped [m, rad].
    slip_error_bound : float
        Largest estimate error ``|i_est - i|`` [-] before the design-box clip (``inf``:
        unbounded Gaussian).
    engine : {"compiled", "numpy"}
        ``compiled``: the numba kernel of :mod:`slipbench.closedloop.engine.kernel` where it
        can run the controller (a ``kernel_law()`` that is not None) and
        :mod:`~slipbench.closedloop.engine.policy` chooses it (``SLIPBENCH_KERNEL``: by
        default not for a small job while the kernel is not compiled yet), else, and for
        ``numpy``, the numpy loop below, the reference; ``Traces.engine`` says which ran.
        The MuJoCo plant (``physics.kind == "mujoco"``) runs its own loop whatever this says.
    plant : PlantModel
        The robot's imperfections (delay, lag, ramp, model error, sub-steps); the default is
        the design's ideal plant.  ``wheel_base`` stays the design's: the laws and the
        reference believe it.
    physics : Physics or None
        None: the kinematic plant (3), its true slip ``slip`` (or the per-run process); else
        the physical plant that makes the slip (:mod:`slipbench.closedloop.plants`), its
        robot body and terrain; the slip is then measured, and the slip process unused.
    estimator : EkfParams or IntervalParams or None
        None: the oracle (``simulation.estimator: oracle``), the true slip plus
        ``slip_std``'s noise; else the estimator the controllers' slip estimate comes from
        (:mod:`slipbench.closedloop.estimators.sensing`), reading ``sensors``.
    sensors : Sensors or None
        The robot's encoders, gyro and speed source (with ``estimator``).
    """

    t: NDArray
    ref_wheels: NDArray
    ref_poses: NDArray
    slip: NDArray | None
    slip_kind: str
    slip_params: dict
    slip_bounds: NDArray
    sample_time: float
    wheel_base: float
    max_wheel_speed: float
    initial_error: NDArray
    position_std: float
    heading_std: float
    slip_std: float
    divergence_limit: float
    engine: str = "numpy"
    slip_error_bound: float = math.inf
    plant: PlantModel = field(default_factory=PlantModel)
    physics: Physics | None = None
    estimator: EkfParams | IntervalParams | None = None
    sensors: Sensors | None = None

    def __post_init__(self) -> None:
        if (self.estimator is None) != (self.sensors is None):
            msg = "Scenario: an estimator needs its sensors, and sensors an estimator"
            raise ValueError(msg)

    @property
    def steps(self) -> int:
        return int(self.t.size)

    def metric_spec(
        self, P: NDArray, error_max: NDArray, slip_tolerance: float = math.inf
    ) -> MetricSpec:
        """The :class:`~slipbench.closedloop.traces.MetricSpec` of this scenario for a design's
        ellipsoid ``P`` (3, 3), state box ``error_max`` (3,) [m, m, rad] and tolerated slip
        estimate error ``slip_tolerance`` [-] (delta*; what the estimator's bound is held to)."""
        return MetricSpec.of(
            P,
            error_max,
            self.max_wheel_speed,
            self.sample_time,
            self.divergence_limit,
            slip_tolerance,
        )

    def traces(self, controller, seed: int, engine: str, **runs) -> Traces:
        """The :class:`~slipbench.closedloop.traces.Traces` a loop of ``controller`` on this
        scenario recorded: the sample times, the reference, the controller's name and the seed
        from here, the per-run arrays and counts (``pose``, ``e_true``, ..., ``controller_s``)
        from ``runs`` (every loop, numpy, compiled and MuJoCo, builds its traces here)."""
        return Traces(
            t=np.arange(self.steps + 1) * self.sample_time,
            ref_pose=self.ref_poses,
            ref_wheels=self.ref_wheels,
            controller=getattr(controller, "name", type(controller).__name__),
            seed=int(seed),
            engine=engine,
            **runs,
        )
