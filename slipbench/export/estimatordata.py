"""The slip estimator deployed beside a law: its parameters, the sensors it reads, and their
JSON form (``slipbench.estimator/1``): :func:`write_estimator_json` writes it,
:func:`load_estimator` reads it back.

Only the ``ekf`` and ``interval`` estimators of :mod:`slipbench.closedloop.estimators` are
exported: the ``oracle`` reads the true slip, which no robot has, so there is nothing of it to
run on the robot (:func:`check_exportable` says so).  :func:`estimator_data` builds the
exported estimator from a config's ``simulation.estimator`` and ``simulation.sensors``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from slipbench.closedloop.estimators.ekf import EkfParams
from slipbench.closedloop.estimators.interval import IntervalParams
from slipbench.closedloop.plants.body import RADIUS_PER_BASE
from slipbench.closedloop.sensors import Encoders, Gyro, Sensors, SpeedSource
from slipbench.errors import ArtifactError, UsageError
from slipbench.export.lawdata import read_schema_json
from slipbench.io import json_text, write_text

__all__ = [
    "ESTIMATOR_SCHEMA",
    "EXPORTED",
    "PARAMETER_UNITS",
    "SENSOR_UNITS",
    "EstimatorData",
    "check_exportable",
    "estimator_data",
    "load_estimator",
    "sensors_of",
    "write_estimator_json",
]

ESTIMATOR_SCHEMA = "slipbench.estimator/1"

#: The estimators that run on a robot, by ``simulation.estimator`` name.
EXPORTED: dict[str, type] = {"ekf": EkfParams, "interval": IntervalParams}

#: The unit of every estimator parameter (both estimators' fields).
PARAMETER_UNITS = {
    "wheel_base": "m",
    "sample_time": "s",
    "slip_rate_std": "1/sqrt(s)",
    "encoder_speed_std": "m/s",
    "gyro_std": "rad/s",
    "speed_std": "m/s",
    "gyro_bias": "rad/s",
    "latency": "samples",
    "initial_slip": "-",
    "initial_std": "-",
    "n_sigma": "standard deviations",
    "encoder_error": "m/s",
    "gyro_error": "rad/s",
    "speed_error": "m/s",
    "slip_rate": "1/s",
    "slip_range": "-",
    "sweeps": "passes",
    "margin": "-",
}
#: The unit of every sensor field, as :class:`~slipbench.closedloop.sensors.Sensors` nests them.
SENSOR_UNITS = {
    "encoders": {"counts_per_revolution": "counts/rev", "wheel_radius": "m"},
    "gyro": {
        "rate": "Hz",
        "noise_std": "rad/s",
        "noise_bound": "rad/s; null: unbounded",
        "bias": "rad/s",
    },
    "speed_source": {
        "rate": "Hz",
        "latency": "samples",
        "noise_std": "m/s",
        "noise_bound": "m/s; null: unbounded",
        "dropout": "-",
    },
    "sample_time": "s",
}


def check_exportable(name: str) -> str:
    """``name`` if it is an estimator that runs on a robot (:data:`EXPORTED`).

    Raises
    ------
    UsageError
        For the oracle (it reads the true slip: nothing to run on a robot) and for any other
        name, naming the exported ones.
    """
    if name in EXPORTED:
        return name
    why = (
        "the oracle reads the true slip, which a robot does not have: there is no code of it "
        "to run on the robot"
        if name == "oracle"
        else "not an estimator"
    )
    msg = f"estimator {name!r}: {why}; expected one of {', '.join(EXPORTED)}"
    raise UsageError(msg)


@dataclass(frozen=True)
class EstimatorData:
    """An estimator to deploy: its parameters and the sensors it reads.

    Attributes
    ----------
    params : EkfParams or IntervalParams
        The estimator (:mod:`slipbench.closedloop.estimators.ekf`, ``.interval``).
    sensors : Sensors
        The robot's encoders, gyro and speed source: their rates tell the robot how many gyro
        and speed samples fall into a control sample, and the test vectors are measured with
        them (:mod:`slipbench.closedloop.sensors`).
    """

    params: EkfParams | IntervalParams
    sensors: Sensors

    def __post_init__(self) -> None:
        if type(self.params) not in EXPORTED.values():
            found = type(self.params).__name__
            check_exportable("oracle" if found == "OracleParams" else found)
        if self.params.latency != self.sensors.speed_source.latency:
            msg = (
                f"estimator latency {self.params.latency}: expected the speed source's "
                f"{self.sensors.speed_source.latency} samples"
            )
            raise UsageError(msg)

    @property
    def name(self) -> str:
        """``"ekf"`` or ``"interval"``."""
        return next(n for n, cls in EXPORTED.items() if isinstance(self.params, cls))

    def check_law(self, sample_time: float, wheel_base: float) -> None:
        """The estimator belongs to a law of this T_m [s] and b [m].

        Raises
        ------
        UsageError
            Naming the numbers that differ.
        """
        for what, mine, law in (
            ("sample_time", self.params.sample_time, sample_time),
            ("sample_time of its sensors", self.sensors.sample_time, sample_time),
            ("wheel_base", self.params.wheel_base, wheel_base),
        ):
            if not math.isclose(mine, law, rel_tol=1e-12, abs_tol=0.0):
                msg = f"estimator {what} {mine!r}: expected the law's {law!r}"
                raise UsageError(msg)

    def to_json(self, provenance: dict) -> dict:
        """The ``slipbench.estimator/1`` mapping (see docs/guide/export.md)."""
        return {
            "schema": ESTIMATOR_SCHEMA,
            "estimator": self.name,
            "parameters": dataclasses.asdict(self.params),
            "sensors": dataclasses.asdict(self.sensors),
            "units": {
                "parameters": {k: PARAMETER_UNITS[k] for k in vars(self.params)},
                "sensors": SENSOR_UNITS,
            },
            "provenance": provenance,
        }


def sensors_of(config) -> Sensors:
    """The :class:`~slipbench.closedloop.sensors.Sensors` of a config's
    ``simulation.sensors``, with ``robot.wheel_radius`` (absent: 0.2 b) and ``sample_time``."""
    s = config.simulation.sensors
    robot = config.robot
    radius = robot.wheel_radius or RADIUS_PER_BASE * robot.wheel_base

    def bound(value: float | None) -> float:
        return math.inf if value is None else float(value)

    return Sensors(
        Encoders(s.encoders.counts_per_revolution, float(radius)),
        Gyro(s.gyro.rate, s.gyro.noise_std, bound(s.gyro.noise_bound), s.gyro.bias),
        SpeedSource(
            s.speed_source.rate,
            s.speed_source.latency,
            s.speed_source.noise_std,
            bound(s.speed_source.noise_bound),
            s.speed_source.dropout,
        ),
        float(config.sample_time),
    )


def estimator_data(config) -> EstimatorData | None:
    """The estimator a config's ``simulation.estimator`` names, matched to its sensors
    (``from_sensors``), or None for the oracle (nothing to export).

    The closed loop runs what this returns and the export deploys it: one tuning.  The
    ``interval``'s rho [1/s] and a-priori range are ``simulation.estimator_options.slip_rate``
    and ``.slip_range``, the ``ekf``'s q [1/sqrt(s)] is ``.slip_rate_std``; the other
    parameters are the estimators' defaults.
    """
    name = config.simulation.estimator
    if name == "oracle":
        return None
    sensors = sensors_of(config)
    b = config.robot.wheel_base
    opts = config.simulation.estimator_options
    if check_exportable(name) == "ekf":
        params = EkfParams.from_sensors(sensors, b, slip_rate_std=opts.slip_rate_std)
    else:
        lo, hi = (float(v) for v in opts.slip_range)
        params = IntervalParams.from_sensors(
            sensors, b, slip_rate=opts.slip_rate, slip_range=(lo, hi)
        )
    return EstimatorData(params, sensors)


def write_estimator_json(
    estimator: EstimatorData, provenance: dict, out: Path, *, prefix: str
) -> list[Path]:
    """Write ``<prefix>_estimator.json`` (:meth:`EstimatorData.to_json`, read back by
    :func:`load_estimator`) into the directory ``out``; returns its path."""
    text = json_text(estimator.to_json(provenance), indent=1) + "\n"
    return [write_text(Path(out) / f"{prefix}_estimator.json", text)]


def _finite(value: Any) -> float:
    """A JSON number back to a float (``null``, the JSON of an unbounded noise: inf)."""
    return math.inf if value is None else float(value)


def _from_mapping(cls: type, data: dict, floats_or_inf: tuple[str, ...] = ()) -> Any:
    names = {f.name for f in dataclasses.fields(cls)}
    if set(data) != names:
        msg = f"fields {sorted(data)}, expected {sorted(names)}"
        raise ValueError(msg)
    values = {}
    for f in dataclasses.fields(cls):
        v = data[f.name]
        if f.name in floats_or_inf:
            v = _finite(v)
        elif isinstance(v, list):
            v = tuple(float(x) for x in v)
        values[f.name] = v
    return cls(**values)


def load_estimator(path: Path | str) -> EstimatorData:
    """The estimator of a ``slipbench.estimator/1`` JSON file (``slipbench export`` of a
    config whose ``simulation.estimator`` is ``ekf`` or ``interval``).

    Raises
    ------
    ArtifactError
        For a file that is missing, not JSON, of another schema or estimator, or with missing
        or malformed fields.
    """
    data = read_schema_json(Path(path), ESTIMATOR_SCHEMA, "estimator")
    try:
        cls = EXPORTED[data["estimator"]]
        s = data["sensors"]
        sensors = Sensors(
            _from_mapping(Encoders, s["encoders"]),
            _from_mapping(Gyro, s["gyro"], ("noise_bound",)),
            _from_mapping(SpeedSource, s["speed_source"], ("noise_bound",)),
            float(s["sample_time"]),
        )
        return EstimatorData(_from_mapping(cls, data["parameters"]), sensors)
    except (KeyError, TypeError, ValueError) as exc:
        msg = f"{path}: missing or malformed field ({exc})"
        raise ArtifactError(msg) from exc
