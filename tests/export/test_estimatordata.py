"""The estimator exported beside the law: built from the config's simulation.estimator and
simulation.sensors, its JSON round-trips, its ROS 2 parameters carry every number, and bad
inputs are refused in one line with nothing written (the API and the CLI)."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import pytest
import yaml

import slipbench
from slipbench.cli import main
from slipbench.closedloop import sensors as sn
from slipbench.closedloop.estimators.ekf import EkfParams
from slipbench.closedloop.estimators.interval import IntervalParams
from slipbench.closedloop.estimators.oracle import OracleParams
from slipbench.errors import ArtifactError, UsageError
from slipbench.export import LawData, export_law
from slipbench.export.estimatordata import (
    ESTIMATOR_SCHEMA,
    EstimatorData,
    check_exportable,
    estimator_data,
    load_estimator,
    sensors_of,
)

from ..cli import test_reliability as reliability
from ..conftest import PAPER_YAML

#: The noise bounds the interval estimator needs (the paper config sets none).
BOUNDS = [
    "simulation.sensors.gyro.noise_bound=0.006",
    "simulation.sensors.speed_source.noise_bound=0.05",
]
#: The files of each format: the estimator's, and the law's alone (the export of the oracle).
ESTIMATOR_FILES = {
    "c": {f"slipbench_estimator{end}" for end in (".h", ".c", "_test_vectors.h", "_test.c")},
    "ros2": {"slipbench_estimator_params.yaml"},
    "json": {"slipbench_estimator.json"},
}
LAW_FILES = {
    "c": {f"slipbench_{end}" for end in ("law.h", "law.c", "test_vectors.h", "test.c")}
    | {"Makefile", "CMakeLists.txt"},
    "ros2": {"slipbench_params.yaml"},
    "json": {"slipbench.json"},
}


@pytest.fixture(scope="module")
def law(paper_gains):
    return LawData.from_gains(paper_gains)


good_artifact = reliability.good_artifact  # the paper's artefact, written once (a fixture)


@pytest.fixture
def cli_dir(workdir, good_artifact):
    """A working directory with paper.yaml and its valid artefact artifacts/paper.h5."""
    shutil.copy(PAPER_YAML, workdir / "paper.yaml")
    (workdir / "artifacts").mkdir()
    shutil.copy(good_artifact, workdir / "artifacts" / "paper.h5")
    return workdir


def _names(directory) -> set[str]:
    """The files of an export (not the staging's hidden manifest)."""
    return {p.name for p in directory.iterdir() if not p.name.startswith(".")}


def _config(*items: str):
    return slipbench.load_config(PAPER_YAML, list(items))


def _late_sensors() -> sn.Sensors:
    return sn.Sensors(
        sn.Encoders(512, 0.1),
        sn.Gyro(4.0, 0.004, 0.012, 0.003),
        sn.SpeedSource(5.0, 2, 0.03, 0.09, 0.3),
        0.1,
    )


# ----------------------------------------------------------------------------- the data


def test_the_config_names_the_estimator_and_its_sensors():
    assert estimator_data(_config()) is None  # the oracle: nothing to export
    cfg = _config(
        "simulation.estimator=interval",
        *BOUNDS,
        "simulation.sensors.speed_source.latency=2",
        "simulation.sensors.gyro.bias=0.001",
    )
    est = estimator_data(cfg)
    s = est.sensors
    assert s.encoders == sn.Encoders(2048, 0.2 * 0.5)  # robot.wheel_radius absent: 0.2 b
    assert s.gyro == sn.Gyro(100.0, 0.002, 0.006, 0.001)
    assert s.speed_source == sn.SpeedSource(10.0, 2, 0.02, 0.05, 0.0)
    assert s.sample_time == 0.1
    assert est.name == "interval"
    assert est.params == IntervalParams.from_sensors(s, 0.5, slip_rate=0.5)  # the default rho
    assert est.params.gyro_error == pytest.approx(0.007, rel=1e-12)  # |bias| + bound
    assert est.params.latency == 2

    cfg = _config(
        "simulation.estimator=ekf",
        "robot.wheel_radius=0.08",
        "simulation.sensors.gyro.noise_bound=null",
    )
    est = estimator_data(cfg)
    assert est.name == "ekf"
    assert est.sensors.encoders.wheel_radius == 0.08
    assert math.isinf(est.sensors.gyro.noise_bound)  # null: unbounded
    assert est.params == EkfParams.from_sensors(est.sensors, 0.5, slip_rate_std=0.05)
    assert sensors_of(cfg) == est.sensors


def test_the_estimator_options_tune_what_is_exported():
    opts = "simulation.estimator_options={slip_rate: 0.2, slip_range: [-0.5, 0.9]}"
    est = estimator_data(_config("simulation.estimator=interval", *BOUNDS, opts))
    assert est.params.slip_rate == 0.2
    assert est.params.slip_range == (-0.5, 0.9)
    est = estimator_data(
        _config("simulation.estimator=ekf", "simulation.estimator_options.slip_rate_std=0.01")
    )
    assert est.params.slip_rate_std == 0.01


@pytest.mark.parametrize("name", ["ekf", "interval"])
def test_the_json_round_trips_to_the_same_estimator(tmp_path, law, name):
    items = (
        [f"simulation.estimator={name}", *BOUNDS]
        if name == "interval"
        else [f"simulation.estimator={name}", "simulation.sensors.gyro.noise_bound=null"]
    )
    est = estimator_data(_config(*items))
    files = export_law(law, tmp_path, "json", estimator=est)
    assert {p.name for p in files} == LAW_FILES["json"] | ESTIMATOR_FILES["json"]
    path = tmp_path / "slipbench_estimator.json"
    body = json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert body["schema"] == ESTIMATOR_SCHEMA
    assert body["estimator"] == name
    assert set(body["units"]["parameters"]) == set(body["parameters"])
    assert body["provenance"]["config_sha256"] == law.provenance["config_sha256"]
    assert load_estimator(path) == est
    if name == "ekf":
        assert body["sensors"]["gyro"]["noise_bound"] is None  # unbounded, as JSON says it


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ({"schema": "slipbench.law/1"}, "schema 'slipbench.law/1'"),
        ({"schema": ESTIMATOR_SCHEMA, "estimator": "oracle"}, "missing or malformed"),
        ({"schema": ESTIMATOR_SCHEMA, "estimator": "ekf", "parameters": {}}, "missing or"),
    ],
)
def test_load_estimator_refuses_what_it_cannot_read(tmp_path, body, needle):
    p = tmp_path / "x.json"
    p.write_text(json.dumps(body))
    with pytest.raises(ArtifactError, match=needle):
        load_estimator(p)
    with pytest.raises(ArtifactError, match="not a readable estimator file"):
        load_estimator(tmp_path / "missing.json")


@pytest.mark.parametrize("name", ["ekf", "interval"])
def test_ros2_parameters_carry_every_number(tmp_path, law, name):
    s = _late_sensors()
    params = (
        EkfParams.from_sensors(s, 0.5, slip_rate_std=0.05)
        if name == "ekf"
        else IntervalParams.from_sensors(s, 0.5, slip_rate=0.5)
    )
    files = export_law(law, tmp_path, "ros2", node="tracker", estimator=EstimatorData(params, s))
    assert {p.name for p in files} == LAW_FILES["ros2"] | ESTIMATOR_FILES["ros2"]
    text = (tmp_path / "slipbench_estimator_params.yaml").read_text()
    got = yaml.safe_load(text)["tracker"]["ros__parameters"]["estimator"]
    assert got.pop("name") == name
    sensors = got.pop("sensors")
    want = {k: list(v) if isinstance(v, tuple) else v for k, v in vars(params).items()}
    assert got == want
    for key, value in got.items():  # YAML 1.1 reads every float as a float (1.0e-12, not 1e-12)
        assert type(value) is type(want[key]), key
    assert sensors["sample_time"] == 0.1
    for sensor in ("encoders", "gyro", "speed_source"):
        assert sensors[sensor] == vars(getattr(s, sensor)), sensor
    assert "# [rad/s]" in text
    assert "load both" in text


# ----------------------------------------------------------------------------- refusals


@pytest.mark.bad_input
def test_the_oracle_and_unknown_names_are_refused():
    with pytest.raises(UsageError, match="the oracle reads the true slip"):
        check_exportable("oracle")
    with pytest.raises(UsageError, match="estimator 'kalman': not an estimator; expected one"):
        check_exportable("kalman")
    with pytest.raises(UsageError, match="estimator 'oracle': the oracle reads the true slip"):
        EstimatorData(OracleParams(0.01, (0.1, 0.3)), _late_sensors())


@pytest.mark.bad_input
@pytest.mark.parametrize("fmt", ["c", "ros2", "json"])
@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"sample_time": 0.05}, "estimator sample_time 0.05: expected the law's 0.1"),
        ({"wheel_base": 0.4}, "estimator wheel_base 0.4: expected the law's 0.5"),
    ],
)
def test_an_estimator_of_another_robot_is_refused_with_nothing_written(
    tmp_path, law, fmt, change, needle
):
    s = _late_sensors()
    params = dataclasses.replace(IntervalParams.from_sensors(s, 0.5, slip_rate=0.5), **change)
    with pytest.raises(UsageError, match=needle):
        export_law(law, tmp_path, fmt, estimator=EstimatorData(params, s))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.bad_input
def test_an_estimator_of_other_sensors_is_refused():
    s = _late_sensors()
    params = IntervalParams.from_sensors(s, 0.5, slip_rate=0.5)
    with pytest.raises(UsageError, match="estimator latency 2: expected the speed source's 0"):
        EstimatorData(params, dataclasses.replace(s, speed_source=sn.SpeedSource(5.0)))


# ----------------------------------------------------------------------------- the CLI


@pytest.mark.parametrize("fmt", ["c", "ros2", "json"])
def test_export_writes_the_configured_estimator_beside_the_law(cli_dir, capsys, fmt):
    argv = ["export", "paper.yaml", "--format", fmt, "--out", f"out/{fmt}"]
    assert main([*argv, "--set", "simulation.estimator=ekf"]) == 0
    listed = {line.strip().split("/")[-1] for line in capsys.readouterr().out.splitlines()}
    written = _names(cli_dir / "out" / fmt)
    assert written == LAW_FILES[fmt] | ESTIMATOR_FILES[fmt]
    assert written <= listed
    # the oracle (the default) and an artefact storing it: the law alone, as before
    assert main([*argv[:-1], f"out/{fmt}-oracle"]) == 0
    assert _names(cli_dir / "out" / f"{fmt}-oracle") == LAW_FILES[fmt]
    assert main(["export", "artifacts/paper.h5", "--format", fmt, "--out", f"out/{fmt}-h5"]) == 0
    assert _names(cli_dir / "out" / f"{fmt}-h5") == LAW_FILES[fmt]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) on PATH")
def test_export_over_the_cli_then_make_test_checks_both(cli_dir, capsys):
    from .test_export import _make

    argv = ["export", "paper.yaml", "--out", "out/c", "--set", "simulation.estimator=interval"]
    assert main([*argv, *(x for item in BOUNDS for x in ("--set", item))]) == 0
    assert "check it: make -C out/c test" in capsys.readouterr().out
    out = _make(cli_dir / "out" / "c", "test")
    assert "1200 vectors (double)" in out
    assert "400 estimator vectors (interval, double)" in out
    assert "flag mismatches 0, non-finite input refused: yes" in out


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("items", "extra", "needle"),
    [
        (["simulation.estimator=kalman"], [], "simulation.estimator: expected 'oracle', 'ekf'"),
        (
            ["simulation.estimator=interval", "simulation.sensors.gyro.noise_bound=null"],
            [],
            "sensors.gyro.noise_bound: expected a bound",
        ),
        (["simulation.estimator=ekf", "simulation.sensors.gyro.rate=0"], [], "gyro.rate"),
        (["simulation.estimator=ekf"], ["--prefix", "1x"], "--prefix '1x': expected a C"),
        (["simulation.estimator=ekf"], ["--precision", "half"], "--precision 'half'"),
        (["simulation.estimator=ekf"], ["--node", "9node"], "--node '9node'"),
    ],
)
@pytest.mark.parametrize("fmt", ["c", "ros2", "json"])
def test_bad_estimator_inputs_are_refused_in_one_line(cli_dir, capsys, items, extra, needle, fmt):
    argv = ["export", "paper.yaml", "--format", fmt, "--out", "out/x", *extra]
    for item in items:
        argv += ["--set", item]
    reliability._check(cli_dir, capsys, argv, 2, needle)
