"""One prepared experiment per command: the validated config, its design spec, its hash, the
sampled scenario and the controllers to run, built once and passed down.

:func:`prepare` is where every check that needs no file and no solve happens (the design's
meaning, the trajectory and slip against Gamma, controller names), so a command fails on bad
input before it writes or solves anything.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel

from slipbench.closedloop import trajectories
from slipbench.closedloop.controllers import registry
from slipbench.closedloop.plant import PlantModel
from slipbench.closedloop.plants.body import Body, Physics, Terrain
from slipbench.closedloop.plants.traction import TRACTION_SUBSTEPS
from slipbench.closedloop.simulate import Scenario
from slipbench.config import Config, config_sha256, load_config
from slipbench.design.spec import DesignSpec
from slipbench.errors import ConfigError, UsageError

__all__ = [
    "Prepared",
    "build_scenario",
    "config_of",
    "fast_controllers",
    "plant_model",
    "prepare",
    "resolve_controllers",
    "substeps_of",
]


@dataclass(frozen=True, eq=False)
class Prepared:
    """A validated config with everything derived from it that a command needs.

    Attributes
    ----------
    config : Config
        The validated config.
    spec : DesignSpec
        Its design data, checked for meaning.
    config_sha256 : str
        Hash of its design part (what the gains depend on).
    scenario : Scenario or None
        The sampled reference and slip, as plain arrays (None when prepared for a design
        only, as ``synth`` does).
    controllers : dict
        Name -> parameters of the controllers to run, in table order.
    source : str
        Where the config was read from (for messages; empty when unknown).
    notes : tuple of str
        What reading a recorded reference had to assume (a bag's receive times for its zero
        stamps, ...), one line each, for the caller to print as warnings.
    """

    config: Config
    spec: DesignSpec
    config_sha256: str
    scenario: Scenario | None
    controllers: dict[str, BaseModel]
    source: str = ""
    notes: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return self.config.name

    def range_warning(self) -> str | None:
        """The line ``synth`` prints when ``design.slip`` excludes 0 (every slip estimate on a
        grippy floor is clipped to an edge: the slip-aware laws are biased), else None; see
        ``slipbench.experiments.slip_range.range_warning``."""
        from slipbench.experiments.slip_range import range_warning

        return range_warning(self.config)


def resolve_controllers(config: Config, names: Sequence[str] | None) -> dict[str, BaseModel]:
    """Name -> params: the config's controllers, or ``names`` (each must be registered; blanks
    around names are ignored, and no name at all means the config's controllers).

    A named controller the config does not list runs with its default parameters.

    Raises
    ------
    UsageError
        For an unknown name.
    """
    enabled = config.controllers.enabled()
    if isinstance(names, str):
        names = names.split(",")
    names = [n.strip() for n in names or () if n.strip()]
    if not names:
        return enabled
    out = {}
    for name in names:
        entry = registry.get(name)
        out[name] = enabled.get(name) or entry.params()
    return out


def fast_controllers(names: Sequence[str] | None = None) -> tuple[str, ...]:
    """``names`` (default: every registered controller) without those the registry marks slow
    (``adaptive_lp``): the default of ``sweep --compare`` and of the benchmark's compare."""
    if names is None:
        names = registry.names()
    return tuple(n for n in names if not registry.get(n).slow)


def build_scenario(config: Config, spec: DesignSpec) -> Scenario:
    """Sample the config's trajectory and slip process and check them against Gamma.

    Raises
    ------
    ConfigError
        When the reference wheel speeds or a deterministic slip leave the design box (the
        kinematic plant only: a physical one does not use ``simulation.slip``), the input
        delay is not shorter than the run, or the MuJoCo plant cannot be built (MuJoCo not
        installed, :func:`physics_of`'s refusals, a model that does not compile or lacks a
        named part, a step that does not divide T_m).
    """
    T, b = spec.sample_time, spec.wheel_base
    t = trajectories.time_grid(trajectories.duration_of(config.trajectory), T)
    ref = trajectories.reference_wheels(
        config.trajectory, t, b, spec.v_ref_bounds, config.robot.wheel_radius
    )
    lo, hi = spec.v_ref_bounds
    trajectories.check_in_box("trajectory", t, ref, lo, hi, "the reference wheel speed")
    sim = config.simulation
    physics = physics_of(config)
    kind, params = trajectories.slip_section_params(sim.slip)
    slip = None
    if not trajectories.SLIP_KINDS[kind].per_run:
        slip = trajectories.slip_profile(kind, params, t, spec.slip_bounds)
        if physics is None:  # a physical plant makes its own slip: simulation.slip is unused
            trajectories.check_in_box(
                "simulation.slip", t, slip, *spec.slip_bounds, "the true slip"
            )
    elif "start" in params and physics is None:
        start = np.asarray(params["start"])[None, :]
        trajectories.check_in_box(
            "simulation.slip.start", t[:1], start, *spec.slip_bounds, "the true slip"
        )
    plant = plant_model(config)
    if plant.input_delay >= t.size:
        msg = (
            f"robot.input_delay: expected fewer samples than the run's {t.size} (no command "
            f"would ever be applied); found {plant.input_delay}"
        )
        raise ConfigError(msg)
    scenario = Scenario(
        t=t,
        ref_wheels=ref,
        ref_poses=trajectories.reference_poses(ref, T, b),
        slip=slip,
        slip_kind=kind,
        slip_params=params,
        slip_bounds=np.asarray(spec.slip_bounds, dtype=float),
        sample_time=T,
        wheel_base=b,
        max_wheel_speed=spec.max_wheel_speed,
        initial_error=np.asarray(sim.initial_error, dtype=float),
        position_std=sim.noise.position_std,
        heading_std=sim.noise.heading_std,
        slip_std=sim.noise.slip_std,
        divergence_limit=sim.divergence_limit,
        engine=sim.engine,
        slip_error_bound=(
            math.inf if sim.noise.slip_error_bound is None else sim.noise.slip_error_bound
        ),
        plant=plant,
        physics=physics,
        **_estimator_of(config),
    )
    if scenario.physics is not None and scenario.physics.kind == "mujoco":
        from slipbench.closedloop.plants import mujoco as mujoco_plant

        mujoco_plant.check_scenario(scenario)  # MuJoCo there, the model compiles, its names
    return scenario


def _estimator_of(config: Config) -> dict:
    """The Scenario's ``estimator`` and ``sensors`` of ``simulation.estimator`` (none for the
    oracle): what ``slipbench export`` deploys, built by the same function
    (:func:`~slipbench.export.estimatordata.estimator_data`)."""
    from slipbench.export.estimatordata import estimator_data

    data = estimator_data(config)
    return {} if data is None else {"estimator": data.params, "sensors": data.sensors}


def physics_of(config: Config) -> Physics | None:
    """The physical plant of ``config`` (``simulation.plant``, the robot's body with its
    derived defaults, ``simulation.terrain``, ``simulation.mujoco`` as its options); None for
    the kinematic plant.

    Raises
    ------
    ConfigError
        For ``simulation.mujoco.model``: a file that is not there, ``robot.wheel_radius``
        missing (the model's wheels are not known to be 0.2 b), or robot keys the model's own
        bodies and motors replace (``mass``, ``wheel_torque``, ``caster_offset``).
    """
    sim, robot = config.simulation, config.robot
    if sim.plant == "kinematic":
        return None
    options = {} if sim.mujoco is None else sim.mujoco.model_dump(mode="json")
    if options.get("model") is not None:
        _check_model_file(config, options["model"])
    elif "model" in options:
        del options["model"]
    body = Body.derive(
        robot.wheel_base,
        wheel_radius=robot.wheel_radius,
        mass=robot.mass,
        wheel_torque=robot.wheel_torque,
        caster_offset=robot.caster_offset,
    )
    floor = sim.terrain
    if floor is None:
        return Physics(sim.plant, body, options=options)
    terrain = Terrain(
        friction=floor.friction,
        rolling_resistance=floor.rolling_resistance,
        patches=np.array([p.region for p in floor.patches], dtype=float).reshape(-1, 4),
        patch_friction=np.array([p.friction for p in floor.patches], dtype=float),
        patch_rolling_resistance=np.array(
            [p.rolling_resistance for p in floor.patches], dtype=float
        ),
    )
    return Physics(sim.plant, body, terrain, options)


def _check_model_file(config: Config, path: str) -> None:
    """Refuse a ``simulation.mujoco.model`` that is not a file, and the robot keys it makes
    meaningless (one line each, naming the key)."""
    from pathlib import Path

    from slipbench.io import require_file

    robot = config.robot
    for key in ("mass", "wheel_torque", "caster_offset"):
        if getattr(robot, key) is not None:
            msg = (
                f"robot.{key}: simulation.mujoco.model has its own bodies and motors; expected "
                f"no robot.{key} with it, found {getattr(robot, key)}"
            )
            raise ConfigError(msg)
    if robot.wheel_radius is None:
        msg = (
            "robot.wheel_radius: expected the radius of the wheels of simulation.mujoco.model "
            "[m] (the measured slip and the wheel commands need it); found none"
        )
        raise ConfigError(msg)
    try:
        require_file(Path(path), ConfigError, missing="no such file", kind="an MJCF file")
    except ConfigError as exc:
        msg = f"simulation.mujoco.model: {exc}"
        raise ConfigError(msg) from None


def plant_model(config: Config) -> PlantModel:
    """The simulated plant's imperfections of ``config`` (``robot.input_delay``,
    ``robot.motor_time_constant``, ``robot.max_wheel_accel``, ``simulation.model_error``,
    ``simulation.substeps``); the defaults give the ideal plant.  The traction plant's
    sub-steps default to :data:`~slipbench.closedloop.plants.traction.TRACTION_SUBSTEPS`
    (its friction needs them; at least the lag's default)."""
    robot, sim = config.robot, config.simulation
    return PlantModel.of(
        input_delay=robot.input_delay,
        motor_time_constant=robot.motor_time_constant,
        max_wheel_accel=robot.max_wheel_accel,
        wheel_base_error=sim.model_error.wheel_base,
        wheel_radius_error=sim.model_error.wheel_radius,
        substeps=substeps_of(config),
    )


def substeps_of(config: Config) -> int | None:
    """``simulation.substeps``, or where it is absent the traction plant's
    :data:`~slipbench.closedloop.plants.traction.TRACTION_SUBSTEPS` (None on the kinematic
    plant: :meth:`~slipbench.closedloop.plant.PlantModel.of` then picks 1, or 4 with lag)."""
    sim = config.simulation
    if sim.substeps is None and sim.plant == "traction":
        return TRACTION_SUBSTEPS
    return sim.substeps


def config_of(config: Config | Prepared | Path | str) -> Config:
    """The validated config of ``config``: itself, a prepared experiment's, or a YAML file's
    (read and validated: ``ConfigError``)."""
    if isinstance(config, Prepared):
        return config.config
    if isinstance(config, str | Path):
        return load_config(config)
    return config


def prepare(
    config: Config | Prepared | Path | str,
    controllers: Sequence[str] | str | None = None,
    *,
    closed_loop: bool = True,
    source: str | None = None,
    fast: bool = False,
) -> Prepared:
    """Validate an experiment once, for several calls: config, design spec, hash, the sampled
    scenario (unless ``closed_loop`` is False) and the controllers.  Every check that needs no
    file and no solve happens here; ``source`` names the config in messages.

    ``config`` is a validated config, a YAML path (read here; ``source`` defaults to it), or an
    experiment prepared already (returned as it is; its controllers cannot be chosen again).
    With ``closed_loop=False`` only the design part is checked (no scenario is sampled).
    ``controllers`` default to the config's (``fast``: without those the registry marks slow).

    Raises
    ------
    DesignRefused
        When the design is meaningless.
    ConfigError
        When the trajectory or slip leaves Gamma.
    UsageError
        For an unknown controller name, or controllers given with a prepared experiment.

    Examples
    --------
    >>> import slipbench
    >>> prep = slipbench.prepare("configs/paper.yaml", ["canudas", "adaptive"])
    >>> prep.scenario.steps, list(prep.controllers)
    (600, ['canudas', 'adaptive'])
    """
    if isinstance(config, Prepared):
        if controllers is not None:
            msg = "controllers are chosen when the experiment is prepared, not again"
            raise UsageError(msg)
        return config
    if isinstance(config, str | Path):
        source = str(config) if source is None else source
        config = load_config(config)
    source = source or ""
    if not isinstance(config, Config):
        msg = f"expected a validated Config (slipbench.load_config), found {type(config).__name__}"
        raise UsageError(msg)
    spec = DesignSpec.from_config(config)
    if not closed_loop:
        return Prepared(config, spec, config_sha256(config), None, {}, source)
    if controllers is None and fast:
        controllers = list(fast_controllers(config.controllers.enabled()))
    ctrls = resolve_controllers(config, controllers)
    scenario = build_scenario(config, spec)
    notes = trajectories.notes_of(config.trajectory)
    return Prepared(config, spec, config_sha256(config), scenario, ctrls, source, notes)
