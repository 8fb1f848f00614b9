"""The one configuration model of slipbench (pydantic v2, frozen, unknown keys refused).

The model checks *form*: key names, types, shapes and finiteness.  Whether a design is
*meaningful* (bounds ordered, slip below one, Q PSD, ...) is decided by
:meth:`slipbench.design.spec.DesignSpec.from_config`, which refuses with the numbers.

The tagged unions ``trajectory`` and ``simulation.slip`` and the ``controllers`` section are
built from the registries of :mod:`slipbench.closedloop.trajectories` and
:mod:`slipbench.closedloop.controllers.registry`: a new kind or controller appears here by
registering itself there.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    Field,
    SerializerFunctionWrapHandler,
    ValidationInfo,
    create_model,
    field_validator,
    model_serializer,
    model_validator,
)

from slipbench.closedloop.controllers import registry
from slipbench.closedloop.engine.noise import seed_problem
from slipbench.closedloop.estimators import NAMES as ESTIMATOR_NAMES
from slipbench.closedloop.trajectories import SLIP_KINDS, TRAJECTORY_KINDS
from slipbench.fields import (
    Matrix2,
    Matrix3,
    NonNegative,
    Number,
    Pair,
    Positive,
    StrictModel,
    Triple,
)

__all__ = [
    "CONTROLLER_NAMES",
    "ESTIMATOR_NAMES",
    "MUJOCO_NAMES",
    "PLANT_KEYS",
    "RECORDING_KEYS",
    "SLIP_NAMES",
    "TRAJECTORY_NAMES",
    "Config",
    "Controllers",
    "Design",
    "Encoders",
    "EstimatorOptions",
    "Gyro",
    "ModelError",
    "Mujoco",
    "Noise",
    "Patch",
    "Robot",
    "Sensors",
    "Simulation",
    "SpeedSource",
    "Terrain",
]

_Strict = StrictModel


#: Keys of ``robot`` that describe the simulated plant only (:mod:`slipbench.closedloop.plant`)
#: and their defaults (the ideal plant): the design does not depend on them, so they never
#: enter the config hash, and a dump leaves them out while they hold their defaults.
PLANT_KEYS = {
    "input_delay": 0,
    "motor_time_constant": 0.0,
    "max_wheel_accel": None,
    "mass": None,
    "wheel_torque": None,
    "caster_offset": None,
}
#: Keys of ``robot`` that neither the design nor the plant uses, only the reading and writing
#: of recorded data (a JointState's rad/s): out of the config hash, and out of a dump at their
#: defaults, as the plant keys; in :meth:`Config.plant_dict` when set (a simulated result
#: depends on them through a recorded reference).
RECORDING_KEYS = {"wheel_radius": None}
_NOT_DESIGN = {**PLANT_KEYS, **RECORDING_KEYS}


class Robot(_Strict):
    """Geometry and actuator limit of the differential-drive robot, and the imperfections of
    the simulated one (delay, lag, ramp: plant keys the design and its certificate ignore)."""

    wheel_base: Number = Field(description="b: distance between the wheel centres [m].")
    max_wheel_speed: Number = Field(
        description="v^M: largest linear wheel speed the actuators deliver [m/s] (Table 1)."
    )
    min_wheel_speed: NonNegative = Field(
        default=0.0,
        description="Lowest wheel speed the design may command [m/s] (>= 0); a certified "
        "bound only with design.input_bounds: both (the paper imposes none, footnote 1).",
    )
    input_delay: Annotated[int, Field(strict=True, ge=0)] = Field(
        0,
        description="d [samples]: the wheel command computed at sample k is applied from "
        "sample k + d; the first d samples apply the reference wheel speeds (simulation only; "
        "not covered by the certificate).",
    )
    motor_time_constant: NonNegative = Field(
        0.0,
        description="tau [s]: each wheel's rim speed follows its command as a first-order lag, "
        "solved exactly within the sample; 0: none (simulation only; not covered by the "
        "certificate).",
    )
    max_wheel_accel: Positive | None = Field(
        None,
        description="a [m/s^2]: the motor driver's ramp, the applied wheel speed changes by at "
        "most a T_m per sample (before the saturation to [0, v^M]); absent: none (simulation "
        "only; not covered by the certificate).",
    )
    wheel_radius: Positive | None = Field(
        None,
        description="r [m]: the wheels' radius, to read and write wheel speeds in rad/s "
        "(sensor_msgs/msg/JointState in ROS 2 bags) and for the physical plants; absent: "
        "0.2 b there; the design does not use it.",
    )
    mass: Positive | None = Field(
        None,
        description="m [kg] of the whole robot, for the physical plants (simulation.plant: "
        "traction or mujoco); absent: 80.8 kg/m^2 times b^2 (20.2 kg at b = 0.5 m).",
    )
    wheel_torque: Positive | None = Field(
        None,
        description="Largest torque of each wheel's motor [N m], for the physical plants; "
        "absent: 0.3 m g r (enough for 0.6 g on two wheels).",
    )
    caster_offset: Positive | None = Field(
        None,
        description="Distance of the passive caster behind the axle [m], for the MuJoCo "
        "plant; absent: 0.5 b.",
    )

    @model_serializer(mode="wrap")
    def _plant_keys_absent_at_default(self, handler: SerializerFunctionWrapHandler) -> dict:
        # keys added after configs, artefacts and sweep caches existed: left out of every dump
        # at their defaults, so the YAML an artefact stores and the cache keys stay as before
        out = handler(self)
        for key, default in _NOT_DESIGN.items():
            if key in out and out[key] == default:
                del out[key]
        return out


class Design(_Strict):
    """Bounds and weights of the LMI problem (40)."""

    wheel_speed_ref: Pair = Field(
        description="[lo, hi] bounds of both reference wheel speeds v_r^ref, v_l^ref [m/s]."
    )
    slip: Pair = Field(
        description="[lo, hi] bounds of both slips i_r, i_l [-], lo <= hi < 1; lo < 0 covers "
        "braking (the ground faster than the rim)."
    )
    error_max: Triple = Field(
        description="State box (37): max |e_x| [m], |e_y| [m], |e_theta| [rad]."
    )
    performance_box: Triple = Field(
        description="Half-widths of the performance region Psi (39): e_x [m], e_y [m], "
        "e_theta [rad]."
    )
    Q: Matrix3 = Field(
        description="State weight Q (3x3, PSD); a list of 3 numbers is its diagonal."
    )
    R: Matrix2 = Field(description="Input weight R (2x2, PD); a list of 2 numbers is its diagonal.")
    model: Literal["paper", "jacobian"] = Field(
        default="paper",
        description="paper: A_gamma of (14) with the paper's alpha_r; jacobian: the Jacobian of "
        "(7) at e=0, u=0, alpha = omega_ref.",
    )
    solver: Literal["clarabel", "cvxopt", "scs"] = Field(
        default="clarabel", description="Conic solver cvxpy hands problem (40) to."
    )
    formulation: Literal["delta", "shift"] = Field(
        default="delta",
        description="delta: (25) divided by T_m, in W = F S + G Y, with the decision variables "
        "scaled by error_max and (eta_bar, eta_bar/b) -- well conditioned at any T_m; shift: "
        "(25) as printed (ill-conditioned as T_m shrinks). Same feasible set and mu.",
    )
    input_bounds: Literal["upper", "both"] = Field(
        default="upper",
        description="upper: (35) bounds the wheel commands by v^M (the paper); both: also from "
        "below by robot.min_wheel_speed, LMIs of the form of (35) with the margin "
        "v_ref^lo/(1 - i^lo) - min_wheel_speed [m/s].",
    )
    slip_estimate_error: NonNegative = Field(
        default=0.0,
        description="delta: bound on |i_w - i_hat_w| the design tolerates [-], 0 <= delta < "
        "slip hi - lo; 0 (the paper): exact slip; > 0: problem (40) robust to estimates off by "
        "up to delta.",
    )
    solver_options: dict[str, bool | int | float | str] = Field(
        default_factory=dict,
        description="Settings merged into every rung of the solver's settings ladder, these "
        "winning (names and types of the solver's own settings, e.g. clarabel max_iter: 200, "
        "tol_gap_rel: 1.0e-9; scs eps_abs: 1.0e-9).",
    )

    @field_validator("slip_estimate_error")
    @classmethod
    def _below_slip_width(cls, value: float, info: ValidationInfo) -> float:
        slip = info.data.get("slip")
        if slip is not None and value > 0 and not value < slip[1] - slip[0]:
            msg = (
                f"a bound below the slip range's width design.slip hi - lo = "
                f"{slip[1] - slip[0]:g} (a bound at the width admits every estimate in the range)"
            )
            raise ValueError(msg)
        return value

    @field_validator("solver_options")
    @classmethod
    def _known_solver_options(cls, value: dict, info: ValidationInfo) -> dict:
        from slipbench.design.solvers import check_options

        return check_options(info.data.get("solver", "clarabel"), value)


TRAJECTORY_NAMES = tuple(TRAJECTORY_KINDS)
SLIP_NAMES = tuple(SLIP_KINDS)
Trajectory = Annotated[
    Union[tuple(k.model for k in TRAJECTORY_KINDS.values())],  # noqa: UP007 (built at run time)
    Field(discriminator="kind"),
]
SlipProcess = Annotated[
    Union[tuple(k.model for k in SLIP_KINDS.values())],  # noqa: UP007 (built at run time)
    Field(discriminator="kind"),
]


class Noise(_Strict):
    """Measurement noise, Gaussian and independent per sample, run and channel."""

    position_std: NonNegative = Field(0.01, description="Std of measured x and y [m].")
    heading_std: NonNegative = Field(0.005, description="Std of measured theta [rad].")
    slip_std: NonNegative = Field(
        0.01, description="Std of the slip estimate the controllers receive [-]."
    )
    slip_error_bound: NonNegative | None = Field(
        None,
        description="Largest |i_est - i| [-]: the Gaussian estimate error is clipped to "
        "[-bound, bound] before the estimate is clipped into design.slip; absent: unbounded.",
    )

    @model_serializer(mode="wrap")
    def _absent_when_unset(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        # a key added after configs, artefacts and sweep caches existed: left out of every dump
        # while unset, so the YAML an artefact stores and the sweep's cache keys stay as before
        out = handler(self)
        if out.get("slip_error_bound", 0.0) is None:
            del out["slip_error_bound"]
        return out


def _root_seed(value: int) -> int:
    """``simulation.seed``: the one seed check (``noise.seed_problem``), in its words."""
    if (expected := seed_problem(value)) is not None:
        raise ValueError(expected)
    return value


Relative = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=-1.0, lt=1.0)]


class ModelError(_Strict):
    """How the simulated robot differs from the one every controller believes (relative)."""

    wheel_base: Relative = Field(
        0.0, description="eps_b: the plant's wheel base is (1 + eps_b) b [-], |eps_b| < 1."
    )
    wheel_radius: tuple[Relative, Relative] = Field(
        (0.0, 0.0),
        description="[eps_r, eps_l]: each wheel delivers (1 + eps) times the rim speed it is "
        "commanded (its radius is (1 + eps) times the design's) [-], |eps| < 1.",
    )

    @property
    def ideal(self) -> bool:
        return self.wheel_base == 0.0 and tuple(self.wheel_radius) == (0.0, 0.0)


class Patch(_Strict):
    """A rectangle of the floor with its own friction and rolling resistance."""

    region: tuple[Number, Number, Number, Number] = Field(
        description="[x_lo, x_hi, y_lo, y_hi] of the rectangle in the world frame [m]."
    )
    friction: Positive = Field(description="mu [-] of tyre on floor inside the rectangle.")
    rolling_resistance: NonNegative = Field(
        0.0, description="c_rr [-] inside the rectangle (see terrain.rolling_resistance)."
    )

    @field_validator("region")
    @classmethod
    def _ordered(cls, value: tuple[float, float, float, float]) -> tuple:
        x_lo, x_hi, y_lo, y_hi = value
        if not (x_lo < x_hi and y_lo < y_hi):
            msg = (
                f"[x_lo, x_hi, y_lo, y_hi] with x_lo < x_hi and y_lo < y_hi [m], found "
                f"{list(value)}"
            )
            raise ValueError(msg)
        return value


class Terrain(_Strict):
    """The floor the physical plants drive on (simulation.plant: traction or mujoco)."""

    friction: Positive = Field(
        1.0,
        description="mu [-]: Coulomb friction of tyre on floor (dry concrete ~1, wet grass "
        "~0.3, ice ~0.1).",
    )
    rolling_resistance: NonNegative = Field(
        0.0,
        description="c_rr [-]: a rolling wheel feels a force c_rr N against its rolling, N its "
        "load (hard floor ~0.01, sand 0.1-0.3).",
    )
    patches: tuple[Patch, ...] = Field(
        (),
        description="Rectangles with their own friction; where they overlap, the last listed "
        "holds.",
    )


#: The names of the generated MuJoCo robot (:mod:`slipbench.closedloop.plants.mjcf`), the
#: defaults of ``simulation.mujoco``'s names (kept here: the config imports nothing of plants).
MUJOCO_NAMES = {
    "chassis": "chassis",
    "wheel_joints": ("wheel_right", "wheel_left"),
    "actuators": ("motor_right", "motor_left"),
}

_Name = Annotated[str, Field(strict=True, min_length=1, max_length=200)]


class Mujoco(_Strict):
    """The MuJoCo plant's own settings (simulation.plant: mujoco)."""

    timestep: Positive | None = Field(
        None,
        description="h [s], MuJoCo's physics step; sample_time must be a whole number of "
        "steps (the command is held over them); absent: 0.001 for the generated robot, the "
        "model's own option timestep for simulation.mujoco.model.",
    )
    model: _Name | None = Field(
        None,
        description="An MJCF file of your own robot and floor replacing the generated one "
        "(relative to the config file's folder); its chassis body (with a free joint, x "
        "forward, z up), wheel joints and their velocity actuators (ctrl in rad/s) are named "
        "by the keys below, and robot.wheel_radius must be its wheels' radius.",
    )
    chassis: _Name = Field(
        MUJOCO_NAMES["chassis"],
        description="The chassis body of simulation.mujoco.model (its pose is the robot's).",
    )
    wheel_joints: tuple[_Name, _Name] = Field(
        MUJOCO_NAMES["wheel_joints"],
        description="The right and left wheel hinges of simulation.mujoco.model (positive "
        "angle forward).",
    )
    actuators: tuple[_Name, _Name] = Field(
        MUJOCO_NAMES["actuators"],
        description="The velocity actuators of the right and left wheel joints of "
        "simulation.mujoco.model (ctrl: the target wheel speed in rad/s).",
    )

    @model_validator(mode="after")
    def _names_need_a_model(self) -> Mujoco:
        if self.model is None:
            for key, default in MUJOCO_NAMES.items():
                if getattr(self, key) != default:
                    msg = (
                        f"@{key}: expected the generated robot's {default!r} without "
                        "simulation.mujoco.model (the names are those of your own model "
                        f"file); found {getattr(self, key)!r}"
                    )
                    raise ValueError(msg)
        return self


Probability = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0, le=1.0)]


class Encoders(_Strict):
    """Incremental wheel encoders: the rim speeds from count differences over T_m."""

    counts_per_revolution: Annotated[int, Field(strict=True, ge=1)] = Field(
        2048,
        description="N_c [counts/rev]: edges counted per wheel turn (4 times the lines of a "
        "quadrature encoder); a measured rim speed is off by less than 2 pi r / (N_c T_m) "
        "[m/s], r the wheel radius (robot.wheel_radius, absent: 0.2 b).",
    )


class Gyro(_Strict):
    """A yaw-rate gyro."""

    rate: Positive = Field(
        100.0,
        description="f_g [Hz]: its sampling rate; a control sample gets the mean of the gyro "
        "samples in it, and holds the last (stale) when there is none.",
    )
    noise_std: NonNegative = Field(0.002, description="sigma_g [rad/s]: white noise of a sample.")
    noise_bound: NonNegative | None = Field(
        0.006,
        description="Largest |noise| of a sample [rad/s] (the Gaussian is clipped to it; "
        "0.006: 3 times the default noise_std); null: unbounded, which the interval "
        "estimator refuses.",
    )
    bias: Number = Field(0.0, description="beta [rad/s]: the constant offset of every sample.")


class SpeedSource(_Strict):
    """A ground-speed source: GNSS Doppler, or visual or lidar odometry's body velocity."""

    rate: Positive = Field(
        10.0,
        description="f_s [Hz]: its sampling rate; between its samples the last value is held "
        "and marked invalid.",
    )
    latency: Annotated[int, Field(strict=True, ge=0)] = Field(
        0, description="L [samples]: the value of sample k arrives with sample k + L."
    )
    noise_std: NonNegative = Field(0.02, description="sigma_v [m/s]: white noise of a sample.")
    noise_bound: NonNegative | None = Field(
        0.05,
        description="Largest |noise| of a sample [m/s] (the Gaussian is clipped to it; 0.05: "
        "2.5 times the default noise_std); null: unbounded, which the interval estimator "
        "refuses.",
    )
    dropout: Probability = Field(
        0.0,
        description="p [-] in [0, 1]: the probability that a measurement is lost (1: no "
        "speed source).",
    )


class Sensors(_Strict):
    """The robot's own sensors, which the ekf and interval slip estimators read."""

    encoders: Encoders = Field(default_factory=Encoders)
    gyro: Gyro = Field(default_factory=Gyro)
    speed_source: SpeedSource = Field(default_factory=SpeedSource)


class EstimatorOptions(_Strict):
    """The tuning of the ekf and interval slip estimators that their sensors do not give: the
    closed loop runs it and ``slipbench export`` deploys it (one function builds both,
    ``slipbench.export.estimatordata.estimator_data``)."""

    slip_rate: NonNegative = Field(
        0.5,
        description="rho [1/s] of the interval estimator: the largest rate of change of each "
        "slip it assumes (its interval grows by rho T_m a sample; 0.5: 0.05 a sample at "
        "T_m = 0.1 s). Its guarantee holds only while the true slip changes no faster.",
    )
    slip_range: Pair = Field(
        (-1.0, 1.0),
        description="[lo, hi] [-] of the interval estimator: the a-priori range of each slip "
        "(its interval before any measurement, and its widest), lo < hi; -1: braking, 1: a "
        "wheel spinning in place.",
    )
    slip_rate_std: NonNegative = Field(
        0.05,
        description="q [1/sqrt(s)] of the ekf: each slip is a random walk whose variance grows "
        "by q^2 T_m a sample (0.05: a std of 0.016 a sample at T_m = 0.1 s).",
    )

    @field_validator("slip_range")
    @classmethod
    def _ordered(cls, value: tuple[float, float]) -> tuple[float, float]:
        if not value[0] < value[1]:
            msg = f"lo < hi (an a-priori range of each slip [-]); found [{value[0]}, {value[1]}]"
            raise ValueError(msg)
        return value


class Simulation(_Strict):
    """The Monte Carlo closed loop."""

    initial_error: Triple = Field(
        (0.2, -0.2, 0.1), description="e(0) = [e_x, e_y, e_theta] [m, m, rad]."
    )
    slip: SlipProcess = Field(
        default_factory=lambda: SLIP_KINDS["paper"].model(kind="paper"),
        description="The true slip of the kinematic plant (the physical plants, "
        "simulation.plant: traction or mujoco, measure theirs and do not use it).",
    )
    noise: Noise = Field(default_factory=Noise)
    runs: Annotated[int, Field(strict=True, ge=1)] = Field(
        20, description="Monte Carlo runs for compare."
    )
    seed: Annotated[int, Field(strict=True), AfterValidator(_root_seed)] = Field(
        0, description="Root seed, an integer in [0, 2^64) (the 64-bit Philox key)."
    )
    engine: Literal["compiled", "numpy"] = Field(
        "compiled",
        description="compiled: the numba kernel (same arithmetic, run-parallel); numpy: the "
        "reference loop. Controllers the kernel cannot run use numpy.",
    )
    divergence_limit: Positive = Field(
        5.0, description="A run whose error norm |e| exceeds this [m, rad] is stopped, diverged."
    )
    model_error: ModelError = Field(
        default_factory=ModelError,
        description="The plant's wheel base and radii relative to the design's (simulation "
        "only; not covered by the certificate).",
    )
    substeps: Annotated[int, Field(strict=True, ge=1, le=1000)] | None = Field(
        None,
        description="Sub-steps of the pose integration per sample, each an exact arc of the "
        "sub-step's mean rim speeds; absent: 1 (the exact arc) without motor lag, 4 with it, "
        "and 20 on the traction plant (its friction's time step, 5 ms at T_m = 0.1 s); the "
        "MuJoCo plant takes simulation.mujoco.timestep's steps instead.",
    )
    plant: Literal["kinematic", "traction", "mujoco"] = Field(
        "kinematic",
        description="kinematic: the paper's model (3), the true slip is simulation.slip; "
        "traction: (3) with each wheel's ground force bounded by mu N (the slip and sideways "
        "skid follow from the terrain; simulation.slip is not used); mujoco: a rigid-body "
        "robot generated from the robot section on the terrain, in MuJoCo, its slip made by "
        "contact friction and measured (simulation.slip is not used; pip install "
        "'slipbench[physics]').",
    )
    terrain: Terrain | None = Field(
        None,
        description="The floor of the traction and mujoco plants; absent: mu = 1, no rolling "
        "resistance, no patches.",
    )
    mujoco: Mujoco | None = Field(
        None,
        description="The MuJoCo plant's settings (simulation.plant: mujoco): the physics step "
        "and, optionally, your own MJCF model; absent: the generated robot at a 1 ms step.",
    )
    estimator: Literal[ESTIMATOR_NAMES] = Field(  # type: ignore[valid-type]
        "oracle",
        description="The slip estimate the controllers get. oracle: the true slip with "
        "simulation.noise's error, clipped into design.slip; ekf: a Kalman filter on the slips "
        "from simulation.sensors; interval: a set-membership estimator from "
        "simulation.sensors, its interval guaranteed to hold the true slip under bounded "
        "sensor errors (needs their noise bounds).",
    )
    sensors: Sensors = Field(
        default_factory=Sensors,
        description="The encoders, gyro and speed source the ekf and interval estimators read.",
    )
    estimator_options: EstimatorOptions = Field(
        default_factory=EstimatorOptions,
        description="The tuning of the ekf (slip_rate_std) and interval (slip_rate, "
        "slip_range) estimators, the same for the closed loop and the export.",
    )

    @model_validator(mode="after")
    def _terrain_needs_a_physical_plant(self) -> Simulation:
        if self.terrain is not None and self.plant == "kinematic":
            msg = (
                "simulation.terrain: the kinematic plant has no floor (its slip is "
                "simulation.slip); set simulation.plant to traction or mujoco, or remove "
                "simulation.terrain"
            )
            raise ValueError(msg)
        if self.mujoco is not None and self.plant != "mujoco":
            msg = (
                f"@mujoco: the settings of the MuJoCo plant; expected simulation.plant: mujoco "
                f"with them, found simulation.plant: {self.plant}"
            )
            raise ValueError(msg)
        if self.mujoco is not None and self.mujoco.model is not None and self.terrain is not None:
            msg = (
                "@terrain: simulation.mujoco.model brings its own floor; expected no "
                "simulation.terrain with it (set the friction in your model file)"
            )
            raise ValueError(msg)
        return self

    @model_validator(mode="after")
    def _interval_needs_bounded_sensors(self) -> Simulation:
        if self.estimator != "interval":
            return self
        for name, unit in (("gyro", "rad/s"), ("speed_source", "m/s")):
            sensor = getattr(self.sensors, name)
            if sensor.noise_bound is None and sensor.noise_std > 0:
                msg = (
                    f"@sensors.{name}.noise_bound: expected a bound [{unit}] for "
                    f"simulation.estimator: interval (its interval holds the slip under "
                    f"bounded sensor errors only); found None"
                )
                raise ValueError(msg)
        return self

    @model_serializer(mode="wrap")
    def _plant_keys_absent_at_default(self, handler: SerializerFunctionWrapHandler) -> dict:
        # as Robot's: the model error and the sub-steps leave a dump alone at their defaults
        out = handler(self)
        if out.get("substeps", 0) is None:
            del out["substeps"]
        if out.get("plant") == "kinematic":
            del out["plant"]
        if "terrain" in out and out["terrain"] is None:
            del out["terrain"]
        if "mujoco" in out and out["mujoco"] is None:
            del out["mujoco"]
        if "model_error" in out and self.model_error.ideal:
            del out["model_error"]
        if out.get("estimator") == "oracle":
            del out["estimator"]
        if "sensors" in out and self.sensors == Sensors():
            del out["sensors"]
        if "estimator_options" in out and self.estimator_options == EstimatorOptions():
            del out["estimator_options"]
        return out


class _ControllersBase(StrictModel):
    """The controllers to compare; a controller left out is not run."""

    def enabled(self) -> dict[str, BaseModel]:
        """Name -> parameters of the controllers listed (in the registry's table order)."""
        return {k: v for k in type(self).model_fields if (v := getattr(self, k)) is not None}


CONTROLLER_NAMES = registry.names()
Controllers = create_model(
    "Controllers",
    __base__=_ControllersBase,
    __doc__=_ControllersBase.__doc__,
    **{e.name: (e.params | None, Field(None, description=e.summary)) for e in registry.entries()},
)


def _all_controllers() -> BaseModel:
    return Controllers(**{e.name: e.params() for e in registry.entries()})


class Config(_Strict):
    """A whole slipbench experiment."""

    name: str = Field(
        pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$",
        max_length=100,
        description="Experiment name; the artefact is artifacts/<name>.h5.",
    )
    robot: Robot
    sample_time: Number = Field(description="T_m: controller sampling period [s].")
    design: Design
    trajectory: Trajectory = Field(
        default_factory=lambda: TRAJECTORY_KINDS["paper"].model(kind="paper")
    )
    simulation: Simulation = Field(default_factory=Simulation)
    controllers: Controllers = Field(default_factory=_all_controllers)  # type: ignore[valid-type]

    def design_dict(self) -> dict[str, Any]:
        """The design-relevant part of the config (what the gains depend on), JSON-ready."""
        out = self.model_dump(mode="json", include={"robot", "sample_time", "design"})
        # the plant's imperfections and the wheel radius are no input of the design: never in
        # the hash
        for key in _NOT_DESIGN:
            out["robot"].pop(key, None)
        # keys added after artefacts existed leave the hash alone at their defaults
        if out["robot"].get("min_wheel_speed") == 0.0:
            del out["robot"]["min_wheel_speed"]
        if out["design"].get("input_bounds") == "upper":
            del out["design"]["input_bounds"]
        if out["design"].get("slip_estimate_error") == 0.0:
            del out["design"]["slip_estimate_error"]
        return out

    def plant_dict(self) -> dict[str, Any]:
        """The ``robot`` plant keys (``PLANT_KEYS``) that differ from the ideal plant and
        the ``RECORDING_KEYS`` that are set, JSON-ready (empty for the ideal plant without
        them): what a simulated result depends on besides :meth:`design_dict`, the
        ``trajectory`` and the ``simulation`` sections."""
        dumped = self.robot.model_dump(mode="json")
        return {k: v for k, v in dumped.items() if k in _NOT_DESIGN}
