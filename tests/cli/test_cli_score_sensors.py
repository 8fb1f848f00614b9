"""``score`` of a bag from raw sensor topics (issue 33, item 4): a bag written by ``sim --bag``'s
writer, with the raw sensor topics of that simulated run added (wheel speeds as a
``sensor_msgs/JointState``, the gyro as a ``sensor_msgs/Imu``, the ground speed as a
``geometry_msgs/TwistStamped`` or a ``nav_msgs/Odometry``: the measurements the simulation's
sensors made, at their own stamps), runs the estimator and scores its estimate against the
true slip on ``--slip-topic``.

Independent reasons for the expected values: the run's ``trace.csv`` holds the estimate and the
bound the closed loop computed (its own sensor model and estimator steps, no bag, no
resampling), and its score is tested elsewhere to be what ``compare`` reports; the interval's
guarantee is checked against the true slip directly.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import slipbench.api as api
from slipbench.closedloop.metrics import ESTIMATOR_METRICS
from slipbench.experiments.obtain import ensure_gains
from slipbench.experiments.prepare import prepare

from ..bags import fixtures as B
from ..closedloop.estimators.recording import recorded, simulated_measurements
from ..conftest import PAPER_YAML, run_cli
from .test_reliability import _check

RADIUS = 0.1
SETS = {"robot.wheel_radius": RADIUS, "trajectory.duration": 20.0}
SET_ARGS = [a for k, v in SETS.items() for a in ("--set", f"{k}={v}")]
SEED = 3
RAW = ["--joint-state-topic", "/adaptive/joint_states", "--imu-topic", "/adaptive/imu"]
RAW += ["--speed-topic", "/adaptive/speed"]
TRUTH = ["--pose-topic", "/adaptive/odom", "--slip-topic", "/adaptive/slip"]


def _raw_topics(sc, tr, run: int, seed: int, speed_type: str = "twist"):
    """The raw sensor topics of run ``run`` of ``tr``, as a robot would record them."""
    ts = B.typestore()
    samples = recorded(simulated_measurements(sc, tr, run, seed), sc.sensors)
    joints = [
        B.joint_state(ts, int(t), ("right_wheel", "left_wheel"), w / RADIUS)
        for t, w in zip(samples.wheel_t, samples.wheel, strict=True)
    ]
    gyro = [B.imu(ts, int(t), g) for t, g in zip(samples.gyro_t, samples.gyro, strict=True)]
    if speed_type == "twist":
        speed = (
            "geometry_msgs/msg/TwistStamped",
            [
                B.twist_stamped(ts, int(t), v, 0.0)
                for t, v in zip(samples.speed_t, samples.speed, strict=True)
            ],
        )
    else:  # an odometry (visual, lidar) or GNSS as nav_msgs/Odometry: only its twist is read
        speed = (
            "nav_msgs/msg/Odometry",
            [
                B.odometry(ts, int(t), 0.0, 0.0, 0.0, v, 0.0)
                for t, v in zip(samples.speed_t, samples.speed, strict=True)
            ],
        )
    return {
        "/adaptive/joint_states": ("sensor_msgs/msg/JointState", joints),
        "/adaptive/imu": ("sensor_msgs/msg/Imu", gyro),
        "/adaptive/speed": speed,
    }


def _recorded_run(name: str, root):
    """One simulated run of adaptive with the estimator ``name`` on the paper config (20 s) in
    ``root``: its artefact, ``trace.csv``, the bag of ``sim --bag``'s writer (``sim``) and that
    bag with the raw sensor topics (``raw``; ``raw_odom``: the speed as an Odometry)."""
    cfg = api.load_config(PAPER_YAML, {**SETS, "simulation.estimator": name})
    (root / "artifacts").mkdir()
    ensure_gains(prepare(cfg, closed_loop=False), root / "artifacts" / "paper.h5")
    prep = api.prepare(cfg, ["adaptive"], source="configs/paper.yaml")
    result = api.compare(prep, root / "artifacts" / "paper.h5", runs=1, seed=SEED)
    tr = result.traces["adaptive"]
    tr.write_csv(root / "trace.csv")
    result.write_bag(root / "sim")
    sc = prep.scenario
    raw = _raw_topics(sc, tr, 0, SEED)
    B.with_topics(root / "sim", root / "raw", raw)
    B.with_topics(root / "sim", root / "raw_odom", _raw_topics(sc, tr, 0, SEED, "odometry"))
    return root, tr, raw


@pytest.fixture(scope="module")
def interval_run(tmp_path_factory):
    return _recorded_run("interval", tmp_path_factory.mktemp("raw-interval"))


@pytest.fixture(scope="module")
def ekf_run(tmp_path_factory):
    return _recorded_run("ekf", tmp_path_factory.mktemp("raw-ekf"))


def _into(workdir, run):
    root, tr, _ = run
    for entry in root.iterdir():
        (shutil.copytree if entry.is_dir() else shutil.copy)(entry, workdir / entry.name)
    return tr


def _score(capsys, *argv):
    rc, out, err = run_cli(capsys, "score", *argv, *SET_ARGS, "--json")
    assert rc == 0, err
    return json.loads(out)


@pytest.mark.parametrize("bag", ["raw", "raw_odom"])
@pytest.mark.parametrize("name", ["interval", "ekf"])
def test_score_of_raw_sensor_topics_scores_the_estimate_the_simulation_made(
    workdir, capsys, request, name, bag
):
    tr = _into(workdir, request.getfixturevalue(f"{name}_run"))
    want = _score(capsys, "trace.csv", "--set", f"simulation.estimator={name}")["metrics"]
    # the estimator from the option (ekf), or from the config (interval)
    pick = ["--estimator", name] if name == "ekf" else ["--set", f"simulation.estimator={name}"]
    body = _score(capsys, bag, *TRUTH, *RAW, *pick)
    got = body["metrics"]
    for metric in (*ESTIMATOR_METRICS, "slip_error_max", "rms_e_y"):
        assert got[metric] == pytest.approx(want[metric], rel=1e-6, abs=1e-9), metric
    assert body["units"]["slip_error_rms"] == "-"
    if name == "interval":  # bounded noise: the interval holds the true slip in every sample
        assert got["slip_bound_exceeded_fraction"] == 0.0
        assert got["slip_bound_void_fraction"] == 0.0
        assert np.isfinite(tr.slip_bound).all()
    assert 0 < got["slip_error_max"] < 0.2
    # without --slip-topic (a robot's bag: no truth) the estimate's error is n/a, its bound
    # is scored: where the certificate's assumption delta(k) <= delta* held
    alone = _score(capsys, bag, *TRUTH[:2], *RAW, *pick)["metrics"]
    for metric in ("slip_error_rms", "slip_error_max", "slip_bound_exceeded_fraction"):
        assert alone[metric] is None, metric
    for metric in ("slip_bound_within_tolerance_fraction", "slip_bound_mean"):
        assert alone[metric] == pytest.approx(want[metric], rel=1e-6, abs=1e-9), metric


INTERVAL = ["--estimator", "interval"]


def test_control_samples_without_wheel_speeds_are_a_warning_and_widen_the_bound(
    workdir, capsys, interval_run
):
    _into(workdir, interval_run)
    raw = interval_run[2]
    kind, joints = raw["/adaptive/joint_states"]
    kept = [m for m in joints if not 5 <= m.header.stamp.sec < 15]  # 10 s without wheels
    B.with_topics(workdir / "sim", workdir / "gap", {**raw, "/adaptive/joint_states": (kind, kept)})
    full = _score(capsys, "raw", *TRUTH, *RAW, *INTERVAL)["metrics"]
    rc, out, err = run_cli(capsys, "score", "gap", *TRUTH, *RAW, *INTERVAL, *SET_ARGS, "--json")
    assert rc == 0, err
    assert (
        "slipbench: warning: gap: topic /adaptive/odom: 100 of 200 control samples of 0.1 s have "
        "no wheel speed: their gyro and speed are not used, the interval estimator only "
        "predicts there"
    ) in err
    gap = json.loads(out)["metrics"]
    assert gap["slip_bound_mean"] > full["slip_bound_mean"]  # it only predicted: it grew
    assert gap["slip_bound_exceeded_fraction"] == 0.0  # and still holds the true slip


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (
            ["raw", *TRUTH, *RAW[:2], "--imu-topic", "/adaptive/gyro", *INTERVAL],
            "no topic '/adaptive/gyro' (--imu-topic); the bag has:",
        ),
        (
            ["raw", *TRUTH, *RAW[:2], "--imu-topic", "/adaptive/slip", *INTERVAL],
            "topic /adaptive/slip is geometry_msgs/msg/Vector3Stamped, which cannot serve as the "
            "log's imu (--imu-topic): expected sensor_msgs/msg/Imu",
        ),
        (
            ["raw", *TRUTH, *RAW[:2], "--speed-topic", "/adaptive/imu", *INTERVAL],
            "topic /adaptive/imu is sensor_msgs/msg/Imu, which cannot serve as the log's speed "
            "(--speed-topic): expected nav_msgs/msg/Odometry or geometry_msgs/msg/TwistStamped",
        ),
        (
            ["raw", *TRUTH, "--joint-state-topic", "/adaptive/odom", *RAW[2:], *INTERVAL],
            "cannot serve as the log's joint_state (--joint-state-topic): expected "
            "sensor_msgs/msg/JointState",
        ),
        (
            ["raw", *TRUTH, "--joint-state-topic", "/adaptive/missing", *RAW[2:], *INTERVAL],
            "no topic '/adaptive/missing' (--joint-state-topic)",
        ),
        (
            ["raw", *TRUTH, *RAW],
            "raw sensor topics need a slip estimator that reads sensors: set simulation.estimator "
            "to ekf or interval (score --estimator), found oracle",
        ),
        (
            ["raw", *TRUTH, *RAW, "--estimator", "kalman"],
            "--estimator: expected one of ekf, interval, found 'kalman'",
        ),
        (["raw", *TRUTH, *INTERVAL], "--estimator runs on raw sensor topics"),
        (
            ["raw", *TRUTH, *RAW[2:], *INTERVAL],
            "--imu-topic, --speed-topic: the slip estimator needs the wheel speeds too: give "
            "--joint-state-topic",
        ),
        (["raw", *TRUTH, *RAW[:2], *INTERVAL], "--joint-state-topic alone: the slip is observable"),
        (
            ["raw", *TRUTH, *RAW, *INTERVAL, "--slip-estimate-topic", "/adaptive/slip_estimate"],
            "--slip-estimate-topic and --joint-state-topic, --imu-topic, --speed-topic: the slip "
            "estimate is either recorded or estimated from the sensor topics",
        ),
        (
            ["raw", *TRUTH, *RAW, *INTERVAL, "--set", "robot.wheel_radius=null"],
            "topic /adaptive/joint_states: sensor_msgs/msg/JointState velocities are in rad/s: set "
            "robot.wheel_radius",
        ),
        (
            ["trace.csv", *RAW, *INTERVAL],
            "trace.csv: topics (joint_state, imu, speed) are for a ROS 2 bag",
        ),
        *[
            (
                [f"few_{role}", *TRUTH, *RAW, *INTERVAL],
                f"few_{role}: topic /adaptive/{topic}: 3 messages, at least 4 are required",
            )
            for role, topic in (("wheels", "joint_states"), ("gyro", "imu"), ("speed", "speed"))
        ],
        (
            ["raw", *TRUTH, *RAW[:4], "--speed-topic", "/adaptive/gnss", *INTERVAL],
            "no topic '/adaptive/gnss' (--speed-topic)",
        ),
        (
            ["nan", *TRUTH, *RAW, *INTERVAL],
            "nan: topic /adaptive/imu: message 5: non-finite sensor value (nan)",
        ),
    ],
)
def test_bad_raw_sensor_inputs_are_one_line_and_write_nothing(
    workdir, capsys, interval_run, argv, needle
):
    _into(workdir, interval_run)
    ts = B.typestore()
    raw = interval_run[2]
    for role, topic in (("wheels", "joint_states"), ("gyro", "imu"), ("speed", "speed")):
        kind, messages = raw[f"/adaptive/{topic}"]
        few = {**raw, f"/adaptive/{topic}": (kind, messages[:3])}
        B.with_topics(workdir / "sim", workdir / f"few_{role}", few)
    gyro = list(raw["/adaptive/imu"][1])
    gyro[4] = B.imu(ts, gyro[4].header.stamp.sec * 10**9 + gyro[4].header.stamp.nanosec, np.nan)
    B.with_topics(
        workdir / "sim", workdir / "nan", {**raw, "/adaptive/imu": ("sensor_msgs/msg/Imu", gyro)}
    )
    _check(workdir, capsys, ["score", *SET_ARGS, *argv], 2, needle)
