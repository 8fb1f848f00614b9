"""The config model: strict keys, types, shapes, finiteness; overrides; the design hash."""

from __future__ import annotations

import pytest

from slipbench.config import (
    apply_overrides,
    config_sha256,
    load_config,
    parse_config,
    read_yaml,
)
from slipbench.errors import ConfigError

from ..conftest import PAPER_YAML


def base():
    return read_yaml(PAPER_YAML)


def test_paper_config_holds_the_papers_values(paper_config):
    c = paper_config
    assert c.robot.wheel_base == 0.5
    assert c.robot.max_wheel_speed == 2.5
    assert c.sample_time == 0.1
    assert c.design.wheel_speed_ref == (0.4, 1.5)
    assert c.design.slip == (0.1, 0.3)
    assert c.design.error_max == (1.0, 1.0, 0.52)
    assert c.design.performance_box == (0.3, 0.3, 0.17)
    assert c.design.Q == ((1, 0, 0), (0, 1, 0), (0, 0, 0.1))
    assert c.design.R == ((10, 0), (0, 10))


@pytest.mark.parametrize(
    ("path", "loc"),
    [((), "bogus"), (("robot",), "robot.bogus"), (("design",), "design.bogus")],
)
def test_unknown_key_is_named_at_every_level(path, loc):
    data = base()
    node = data
    for p in path:
        node = node[p]
    node["bogus"] = 1
    with pytest.raises(ConfigError) as info:
        parse_config(data, "cfg.yaml")
    assert f"cfg.yaml: {loc}: unknown key" in str(info.value)
    assert "allowed:" in str(info.value)


def _refused_in_one_line(override, needle):
    """The config with ``override`` is refused in one line that holds ``needle``."""
    with pytest.raises(ConfigError) as info:
        load_config(PAPER_YAML, [override])
    assert needle in str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("sample_time='fast'", "sample_time: expected a valid number; found 'fast'"),
        ("design.slip=[0.1, .nan]", "design.slip.1: expected a finite number; found nan"),
        ("robot.wheel_base=.inf", "robot.wheel_base: expected a finite number; found inf"),
        ("design.Q=[[1, 2], [3, 4]]", "design.Q: expected 3 numbers (the diagonal) or a full 3x3"),
        ("design.R=[1, 2, 3]", "design.R: expected 2 numbers"),
        ("design.slip=[0.1]", "design.slip"),
        ("design.model=nonlinear", "design.model: expected 'paper' or 'jacobian'"),
        ("design.solver=mosek", "design.solver"),
        ("sample_time=true", "sample_time: expected a valid number; found True"),
        ("name='a/b'", "name"),
    ],
)
def test_wrong_values_name_key_expected_and_found(override, needle):
    _refused_in_one_line(override, needle)


def test_missing_section_is_named():
    data = base()
    del data["design"]
    with pytest.raises(ConfigError, match="design: required key is missing"):
        parse_config(data)


def test_config_is_frozen(paper_config):
    with pytest.raises(ValueError, match="frozen"):
        paper_config.sample_time = 0.2


def test_diagonal_and_full_matrix_give_the_same_config_and_hash():
    a = load_config(PAPER_YAML)
    b = load_config(
        PAPER_YAML, ["design.Q=[[1,0,0],[0,1,0],[0,0,0.1]]", "design.R=[[10,0],[0,10]]"]
    )
    assert a == b
    assert config_sha256(a) == config_sha256(b)


def test_hash_depends_on_design_not_on_name():
    a = load_config(PAPER_YAML)
    assert config_sha256(a) == config_sha256(load_config(PAPER_YAML, ["name=other"]))
    assert config_sha256(a) != config_sha256(load_config(PAPER_YAML, ["design.R=[5,5]"]))
    assert config_sha256(a) == config_sha256(load_config(PAPER_YAML, ["design.R=[10.0, 10]"]))


def test_overrides_index_lists_and_parse_yaml():
    data = apply_overrides(base(), ["design.slip.1=0.25", "design.R=[5,5]", "name=x"])
    assert data["design"]["slip"] == [0.10, 0.25]
    assert data["design"]["R"] == [5, 5]
    assert data["name"] == "x"
    assert base()["design"]["slip"] == [0.10, 0.30]  # the input is not mutated


@pytest.mark.parametrize(
    ("item", "needle"),
    [
        ("noequals", "expected dotted.key=value"),
        ("design.R=[5,", "not valid YAML"),
        ("design.slip.x=1", "is a list; expected an index"),
        ("design.slip.7=1", "index 7 out of range"),
        ("sample_time.x=1", "is a float, not a mapping"),
    ],
)
def test_bad_overrides(item, needle):
    with pytest.raises(ConfigError, match=None) as info:
        apply_overrides(base(), [item])
    assert needle in str(info.value)


def test_override_of_a_missing_key_is_named():
    with pytest.raises(ConfigError, match=r"design\.slipp: unknown key"):
        load_config(PAPER_YAML, ["design.slipp=[0, 0.1]"])


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("", "empty file"),
        ("name: [unclosed\n", "malformed YAML at line"),
        ("- a\n- b\n", "expected a YAML mapping at the top level, found list"),
        ("name: a\nname: b\n", "duplicate key 'name'"),
    ],
)
def test_bad_files(tmp_path, content, needle):
    p = tmp_path / "c.yaml"
    p.write_text(content)
    with pytest.raises(ConfigError) as info:
        load_config(p)
    assert needle in str(info.value)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match="is a directory"):
        load_config(tmp_path)


def test_slip_error_bound_absent_leaves_every_dump_and_hash_as_before():
    import yaml

    from slipbench.config import dump_yaml
    from slipbench.experiments.sweep import CompareRequest, cache_key

    absent = load_config(PAPER_YAML)
    bounded = load_config(PAPER_YAML, ["simulation.noise.slip_error_bound=0.01"])
    assert absent.simulation.noise.slip_error_bound is None
    assert bounded.simulation.noise.slip_error_bound == 0.01
    # unset, the key is in no dump: the YAML an artefact stores and the sweep's cache keys
    # (which dump the simulation section) are those of before the key existed
    noise = absent.model_dump(mode="json", include={"simulation"})["simulation"]["noise"]
    assert noise == {"position_std": 0.01, "heading_std": 0.005, "slip_std": 0.01}
    assert "slip_error_bound" not in dump_yaml(absent)
    assert "slip_error_bound" not in absent.model_dump_json()
    # set, it is dumped and read back
    assert parse_config(yaml.safe_load(dump_yaml(bounded))) == bounded
    # the design hash does not see the simulation; a sweep's compare cache does
    assert config_sha256(bounded) == config_sha256(absent)
    request = CompareRequest(runs=2, seed=0, controllers=("adaptive",))
    assert cache_key(bounded, request) != cache_key(absent, request)
    explicit_none = load_config(PAPER_YAML, ["simulation.noise.slip_error_bound=null"])
    assert cache_key(explicit_none, request) == cache_key(absent, request)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("simulation.plant=bullet", "simulation.plant: expected 'kinematic', 'traction' or"),
        ("simulation.terrain={friction: 0.5}", "set simulation.plant to traction or mujoco"),
        ("robot.mass=0", "robot.mass: expected greater than 0; found 0"),
        ("robot.wheel_torque=-1.0", "robot.wheel_torque: expected greater than 0; found -1.0"),
        ("robot.caster_offset=.inf", "robot.caster_offset: expected a finite number"),
        (
            "simulation={plant: traction, terrain: {friction: 0}}",
            "simulation.terrain.friction: expected greater than 0; found 0",
        ),
        (
            "simulation={plant: traction, terrain: {rolling_resistance: -0.1}}",
            "simulation.terrain.rolling_resistance: expected greater than or equal to 0",
        ),
        (
            "simulation={plant: mujoco, terrain: {patches: [{region: [1, 0, 0, 1], "
            "friction: 0.2}]}}",
            "simulation.terrain.patches.0.region: expected [x_lo, x_hi, y_lo, y_hi] with x_lo <",
        ),
        (
            "simulation={plant: mujoco, terrain: {patches: [{region: [0, 1, 0, 1]}]}}",
            "simulation.terrain.patches.0.friction",
        ),
        (
            "simulation={plant: mujoco, terrain: {floor: 1}}",
            "simulation.terrain.floor",
        ),
    ],
)
def test_physics_keys_name_key_expected_and_found(override, needle):
    _refused_in_one_line(override, needle)


def test_physics_keys_absent_leave_every_dump_and_hash_as_before():
    from slipbench.config import dump_yaml

    absent = load_config(PAPER_YAML)
    physical = load_config(
        PAPER_YAML,
        [
            "simulation.plant=traction",
            "simulation.terrain={friction: 0.3}",
            "robot.mass=15.0",
            "robot.wheel_torque=4.0",
        ],
    )
    dumped = dump_yaml(absent)
    for key in ("plant", "terrain", "mass", "wheel_torque", "caster_offset"):
        assert f"{key}:" not in dumped
    # the physical plant is no input of the design: the hash stays
    assert config_sha256(physical) == config_sha256(absent)
    assert physical.plant_dict() == {"mass": 15.0, "wheel_torque": 4.0}
    assert parse_config(__import__("yaml").safe_load(dump_yaml(physical))) == physical


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("simulation.estimator=kalman", "simulation.estimator: expected 'oracle', 'ekf' or"),
        (
            "simulation.sensors.encoders.counts_per_revolution=0",
            "simulation.sensors.encoders.counts_per_revolution: expected greater than or equal",
        ),
        (
            "simulation.sensors.encoders.counts_per_revolution=1024.5",
            "simulation.sensors.encoders.counts_per_revolution: expected a valid integer",
        ),
        ("simulation.sensors.gyro.rate=0", "simulation.sensors.gyro.rate: expected greater than 0"),
        ("simulation.sensors.gyro.noise_std=-1", "simulation.sensors.gyro.noise_std: expected"),
        ("simulation.sensors.gyro.bias=.nan", "simulation.sensors.gyro.bias: expected a finite"),
        (
            "simulation.sensors.speed_source.latency=1.5",
            "simulation.sensors.speed_source.latency: expected a valid integer; found 1.5",
        ),
        (
            "simulation.sensors.speed_source.dropout=1.5",
            "simulation.sensors.speed_source.dropout: expected less than or equal to 1; found 1.5",
        ),
        (
            "simulation.sensors.speed_source.noise_bound=-0.1",
            "simulation.sensors.speed_source.noise_bound: expected greater than or equal to 0",
        ),
        ("simulation.sensors.lidar={rate: 10}", "simulation.sensors.lidar: unknown key"),
        (
            "simulation={estimator: interval, sensors: {gyro: {noise_bound: null}}}",
            "simulation.sensors.gyro.noise_bound: expected a bound [rad/s] for "
            "simulation.estimator: interval",
        ),
        (
            "simulation={estimator: interval, sensors: {speed_source: {noise_bound: null}}}",
            "simulation.sensors.speed_source.noise_bound: expected a bound [m/s]",
        ),
        (
            "simulation.estimator_options.slip_rate=-0.1",
            "simulation.estimator_options.slip_rate: expected greater than or equal to 0; "
            "found -0.1",
        ),
        (
            "simulation.estimator_options.slip_rate=.inf",
            "simulation.estimator_options.slip_rate: expected a finite number",
        ),
        (
            "simulation.estimator_options.slip_range=[0.5, 0.1]",
            "simulation.estimator_options.slip_range: expected lo < hi (an a-priori range of "
            "each slip [-]); found [0.5, 0.1]",
        ),
        (
            "simulation.estimator_options.slip_range=[0.1]",
            "simulation.estimator_options.slip_range",
        ),
        (
            "simulation.estimator_options.slip_rate_std=-1",
            "simulation.estimator_options.slip_rate_std: expected greater than or equal to 0",
        ),
        (
            "simulation.estimator_options.q=0.1",
            "simulation.estimator_options.q: unknown key",
        ),
    ],
)
def test_estimator_and_sensor_keys_name_key_expected_and_found(override, needle):
    _refused_in_one_line(override, needle)


def test_estimator_and_sensor_keys_at_their_defaults_leave_every_dump_and_hash_as_before():
    import yaml

    from slipbench.config import dump_yaml
    from slipbench.experiments.sweep import CompareRequest, cache_key

    absent = load_config(PAPER_YAML)
    assert absent.simulation.estimator == "oracle"
    assert absent.simulation.sensors.encoders.counts_per_revolution == 2048
    explicit = load_config(
        PAPER_YAML,
        [
            "simulation.estimator=oracle",
            "simulation.sensors.gyro.rate=100.0",
            "simulation.estimator_options.slip_rate=0.5",
        ],
    )
    request = CompareRequest(runs=2, seed=0, controllers=("adaptive",))
    for config in (absent, explicit):
        dumped = config.model_dump(mode="json")["simulation"]
        assert "estimator" not in dumped
        assert "sensors" not in dumped
        assert "estimator_options" not in dumped
        assert "sensors" not in dump_yaml(config)
        assert cache_key(config, request) == cache_key(absent, request)
    interval = load_config(
        PAPER_YAML,
        [
            "simulation.estimator=interval",
            "simulation.sensors={gyro: {noise_bound: 0.01}, speed_source: {noise_bound: 0.05, "
            "latency: 2}}",
        ],
    )
    # set, they are dumped and read back; the design hash does not see them, the cache does
    assert parse_config(yaml.safe_load(dump_yaml(interval))) == interval
    assert config_sha256(interval) == config_sha256(absent)
    assert cache_key(interval, request) != cache_key(absent, request)
    # a noise-free sensor needs no bound for the interval estimator
    exact = load_config(
        PAPER_YAML,
        [
            "simulation.estimator=interval",
            "simulation.sensors={gyro: {noise_std: 0, noise_bound: null}, speed_source: "
            "{noise_std: 0, noise_bound: null}}",
        ],
    )
    assert exact.simulation.sensors.gyro.noise_bound is None


def test_the_estimator_names_are_the_packages():
    from typing import get_args

    from slipbench.closedloop.estimators import NAMES
    from slipbench.config.schema import Simulation

    assert get_args(Simulation.model_fields["estimator"].annotation) == NAMES
    assert NAMES[0] == Simulation.model_fields["estimator"].default
