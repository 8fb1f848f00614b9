"""ROS 2 bags over the CLI: ``score BAG`` and ``compare --include-log BAG`` from an MCAP and an
SQLite bag the tests made (in the layout ``sim --bag`` writes), and ``trajectory.kind: rosbag``.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from slipbench.closedloop.metrics import METRICS
from slipbench.config import load_config
from slipbench.experiments.obtain import ensure_gains
from slipbench.experiments.prepare import prepare

from ..bags import fixtures as B
from ..conftest import PAPER_YAML, run_cli
from .test_reliability import _check

TOPICS = [
    "--pose-topic",
    "/adaptive/odom",
    "--reference-topic",
    "/reference/odom",
    "--cmd-topic",
    "/adaptive/wheel_cmd",
    "--slip-topic",
    "/adaptive/slip",
    "--slip-estimate-topic",
    "/adaptive/slip_estimate",
]


@pytest.fixture(scope="module")
def artifact(tmp_path_factory):
    """The paper design's artefact, as ``synth`` writes it (solved once per module)."""
    path = tmp_path_factory.mktemp("gains") / "paper.h5"
    ensure_gains(prepare(load_config(PAPER_YAML), closed_loop=False), path)
    return path


@pytest.fixture(scope="module")
def trace_text(tmp_path_factory, artifact):
    """One simulated run of ``adaptive`` on the paper config: its trace.csv, as ``sim``
    writes it."""
    import slipbench

    path = tmp_path_factory.mktemp("sim") / "trace.csv"
    slipbench.simulate(PAPER_YAML, artifact, controller="adaptive").write_csv(path)
    return path.read_text()


@pytest.fixture
def bagdir(workdir, artifact, trace_text):
    """The working directory with the paper design's artefact (no solve) and the simulated
    run (``out/one/trace.csv``)."""
    (workdir / "artifacts").mkdir()
    shutil.copy(artifact, workdir / "artifacts" / "paper.h5")
    (workdir / "out" / "one").mkdir(parents=True)
    (workdir / "out" / "one" / "trace.csv").write_text(trace_text)
    return workdir


def _trace(capsys):
    with open("out/one/trace.csv", newline="") as f:
        return list(csv.DictReader(f))


def _bag_of(rows, out, storage: str, b: float = 0.5, q_scale: float = 1.0):
    """The trace's run in the layout of ``sim --bag`` (the bag contract of issue 22); the
    quaternions of the robot's pose multiplied by ``q_scale``."""
    ts = B.typestore()
    ns = [round(float(r["t"]) * 1e9) for r in rows]

    def col(*names):
        a = np.array([[float(r[n]) for n in names] for r in rows])
        a[-1] = np.where(np.isnan(a[-1]), a[-2], a[-1])  # the last row: the previous values
        return a

    pose, ref = col("x", "y", "theta"), col("x_ref", "y_ref", "theta_ref")
    wheels, ref_wheels = col("v_r", "v_l"), col("v_r_ref", "v_l_ref")

    def odom(p, w, k):
        v, omega = (w[k, 0] + w[k, 1]) / 2, (w[k, 0] - w[k, 1]) / b
        return B.odometry(ts, ns[k], *p[k], v, omega)

    def vec(a):
        return (
            "geometry_msgs/msg/Vector3Stamped",
            [B.vector3(ts, s, *a[k]) for k, s in enumerate(ns)],
        )

    n = len(rows)
    topics = {
        "/adaptive/odom": (
            "nav_msgs/msg/Odometry",
            [B.scale_quaternion(odom(pose, wheels, k), q_scale) for k in range(n)],
        ),
        "/reference/odom": ("nav_msgs/msg/Odometry", [odom(ref, ref_wheels, k) for k in range(n)]),
        "/adaptive/wheel_cmd": vec(col("v_r_cmd", "v_l_cmd")),
        "/adaptive/slip": vec(col("i_r", "i_l")),
        "/adaptive/slip_estimate": vec(col("i_r_est", "i_l_est")),
    }
    return B.write_bag(out, topics, storage=storage)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_score_of_a_bag_equals_the_score_of_its_trace(bagdir, capsys, storage):
    rows = _trace(capsys)
    bag = _bag_of(rows, bagdir / "run", storage)
    rc, out, err = run_cli(capsys, "score", "out/one/trace.csv", "--json")
    assert rc == 0, err
    want = json.loads(out)["metrics"]
    for target in (bag, B.the_file(bag)):  # the rosbag2 directory and its lone storage file
        rc, out, err = run_cli(capsys, "score", target, *TOPICS, "--json")
        assert rc == 0, err
        assert err == ""  # no warning: stamped, at sample_time
        got = json.loads(out)["metrics"]
        for metric in METRICS:
            if metric == "virtual_tv":  # the bag has no virtual inputs
                assert got[metric] is None
            elif want[metric] is None:
                assert got[metric] is None, metric
            else:
                assert got[metric] == pytest.approx(want[metric], rel=1e-6, abs=1e-9), metric
    # without --reference-topic: the config's trajectory over the log's times, from the origin
    rc, out, err = run_cli(capsys, "score", bag, "--pose-topic", "/adaptive/odom", "--json")
    assert rc == 0, err
    got = json.loads(out)["metrics"]
    for metric in ("rms_e_x", "rms_e_y", "rms_e_theta", "iae_e_y", "wheel_tv"):
        assert got[metric] == pytest.approx(want[metric], rel=1e-6), metric
    assert got["saturation_fraction"] is None  # no /cmd_vel in this bag: n/a
    rc, out, _ = run_cli(capsys, "score", bag, "--pose-topic", "/adaptive/odom")
    assert "not available from this log: virtual_tv, saturation_fraction" in out


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_compare_includes_a_bag_log(bagdir, capsys, storage):
    rows = _trace(capsys)
    bag = _bag_of(rows, bagdir / f"field.{storage}", storage)
    rc, out, err = run_cli(capsys, "score", bag, *TOPICS, "--json")
    scored = json.loads(out)["metrics"]
    topics = [
        "--log-topic", "pose=/adaptive/odom",
        "--log-topic", "reference=/reference/odom",
        "--log-topic", "cmd=/adaptive/wheel_cmd",
    ]  # fmt: skip
    args = ["compare", "--runs", "2", "--controllers", "adaptive", "--no-plots", "--no-html"]
    rc, out, err = run_cli(capsys, *args, "--include-log", bag, *topics, "--json")
    assert rc == 0, err
    body = json.loads(out)
    assert body["logs"] == {"field": str(bag)}
    log = body["controllers"]["field"]
    assert log["rms_e_y"]["mean"] == pytest.approx(scored["rms_e_y"], rel=1e-12)
    assert log["saturation_fraction"]["runs"] == 1
    assert log["slip_error_max"]["runs"] == 0  # no slip topics given: n/a
    rc, _, err = run_cli(capsys, *args, "--include-log", bag, "--log-topic", "poses=/a")
    assert rc == 2
    assert "--log-topic 'poses=/a': expected ROLE=TOPIC" in err


def _rosbag_config(root, bag: str, **trajectory) -> str:
    data = yaml.safe_load(PAPER_YAML.read_text())
    data["trajectory"] = {"kind": "rosbag", "path": bag, "topic": "/odom", **trajectory}
    (root / "sub").mkdir(exist_ok=True)
    (root / "sub" / "c.yaml").write_text(yaml.safe_dump(data))
    return "sub/c.yaml"


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_compare_runs_from_a_bag_reference(bagdir, capsys, storage):
    ts = B.typestore("jazzy")
    n, radius, speed = 201, 2.0, 0.9
    t = np.arange(n) * 0.1
    a = speed * t / radius
    stamps = [0] * n if storage == "sqlite3" else [10**18 + k * 10**8 for k in range(n)]
    msgs = [
        B.odometry(ts, stamps[k], radius * math.sin(a[k]), radius - radius * math.cos(a[k]), a[k])
        for k in range(n)
    ]
    received = {"/odom": [10**18 + k * 10**8 for k in range(n)]}
    bag = B.write_bag(
        bagdir / "sub" / "ref", {"/odom": ("nav_msgs/msg/Odometry", msgs)},
        storage=storage, store="jazzy", received=received,
    )  # fmt: skip
    lone = B.the_file(bag).name  # relative to the config file, as a csv path
    config = _rosbag_config(bagdir, f"ref/{lone}", duration=15.0)
    args = ["compare", config, "--runs", "2", "--controllers", "canudas,adaptive"]
    rc, out, err = run_cli(capsys, *args, "--no-plots", "--no-html", "--out", "out/bag")
    assert rc == 0, err
    assert "| metric [unit] | canudas | adaptive |" in out
    zero = "every header stamp is zero: the bag's receive times are used"
    assert (zero in err) == (storage == "sqlite3")
    if storage == "sqlite3":
        assert f"slipbench: warning: sub/ref/{lone}: topic /odom: {zero}" in err


# ---------------------------------------------------------------------- issue 36: bad bags


@pytest.mark.bad_input
def test_score_refuses_far_from_unit_quaternions_and_normalises_near_ones(bagdir, capsys):
    rows = _trace(capsys)
    _bag_of(rows, bagdir / "unit", "mcap")
    rc, out, err = run_cli(capsys, "score", "unit", *TOPICS, "--json")
    assert rc == 0, err
    want = json.loads(out)["metrics"]
    for scale, needle in ((2.0, "of norm 2: not a unit"), (1e-3, "of norm 0.001"),
                          (0.0, "zero orientation quaternion")):  # fmt: skip
        _bag_of(rows, bagdir / "bad", "mcap", q_scale=scale)
        _check(bagdir, capsys, ["score", "bad", *TOPICS], 2,
               ("bad: topic /adaptive/odom: message 1: ", needle))  # fmt: skip
        shutil.rmtree(bagdir / "bad")
    _bag_of(rows, bagdir / "near", "mcap", q_scale=1 + 2e-4)
    rc, out, err = run_cli(capsys, "score", "near", *TOPICS, "--json")
    assert rc == 0, err
    assert err.startswith("slipbench: warning: near: topic /adaptive/odom: ")
    assert err.count("\n") == 1
    assert "orientation quaternions are not of unit norm" in err
    got = json.loads(out)["metrics"]
    for metric in ("rms_e_x", "rms_e_y", "rms_e_theta", "iae_e_y"):
        assert got[metric] == pytest.approx(want[metric], rel=1e-9), metric


def _small_bag(out, storage: str = "mcap", n: int = 20):
    """A bag of /odom (a circle at 10 Hz) in ``storage``."""
    ts = B.typestore()
    msgs = [
        B.odometry(ts, 10**18 + k * 10**8, math.sin(0.1 * k), 1 - math.cos(0.1 * k), 0.1 * k)
        for k in range(n)
    ]
    return B.write_bag(out, {"/odom": ("nav_msgs/msg/Odometry", msgs)}, storage=storage)


def _guarded(root, argv, needle: str, timeout: float = 20.0) -> str:
    """``slipbench ARGV`` in a subprocess killed (SIGKILL) after ``timeout`` s, so a reader that
    blocks fails the test instead of hanging it: one line, exit 2, no warning, no file changed."""
    import os
    import subprocess
    import sys

    from ..conftest import ROOT
    from .test_reliability import tree

    before = tree(root)
    env = {**os.environ, "PYTHONWARNINGS": "always", "PYTHONPATH": str(ROOT)}
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "slipbench", *map(str, argv)],
            cwd=root, capture_output=True, text=True, timeout=timeout, env=env, check=False,
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        pytest.fail(f"slipbench {' '.join(map(str, argv))} blocked for {timeout} s")
    err = proc.stderr
    assert proc.returncode == 2, (proc.returncode, err[-2000:])
    assert err.startswith("slipbench: error: "), err[-2000:]
    assert err.count("\n") == 1, err
    assert needle in err, err
    assert "Warning" not in err, err
    assert "Traceback" not in err, err
    assert tree(root) == before, "a bad input created or changed a file"
    return err


def _fifo_in(bag, name: str | None = None):
    """Replace the storage file of ``bag`` (or its entry ``name``) by a FIFO."""
    import os

    target = B.the_file(bag) if name is None else bag / name
    if target.is_dir():
        target.rmdir()
    else:
        target.unlink()
    os.mkfifo(target)
    return target


def _reference_config(root, bag) -> str:
    data = yaml.safe_load(PAPER_YAML.read_text())
    data["trajectory"] = {"kind": "rosbag", "path": str(bag), "topic": "/odom"}
    (root / "c.yaml").write_text(yaml.safe_dump(data))
    return "c.yaml"


COMMANDS = {
    "score": lambda bag: ["score", bag],
    "include-log": lambda bag: ["compare", "--include-log", bag, "--no-plots", "--runs", "1"],
    "reference": lambda bag: ["compare", _reference_config(Path.cwd(), bag), "--no-plots"],
}


@pytest.mark.bad_input
@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_fifo_in_a_bag_is_refused_never_opened(workdir, storage, command):
    bag = _small_bag(workdir / "dir_fifo", storage)
    fifo = _fifo_in(bag)
    argv = COMMANDS[command]("dir_fifo")
    _guarded(workdir, argv, f"dir_fifo/{fifo.name}: not a regular file (a device, FIFO or socket)")


@pytest.mark.bad_input
@pytest.mark.parametrize("kind", ["fifo", "directory"])
def test_a_metadata_yaml_that_is_no_file_is_refused(workdir, kind):
    bag = _small_bag(workdir / "b")
    if kind == "fifo":
        _fifo_in(bag, "metadata.yaml")
        needle = "b/metadata.yaml: not a regular file (a device, FIFO or socket), expected a YAML"
    else:
        (bag / "metadata.yaml").unlink()
        (bag / "metadata.yaml").mkdir()
        needle = "b/metadata.yaml: is a directory, expected a YAML file"
    for argv in (COMMANDS["score"]("b"), COMMANDS["reference"]("b")):
        _guarded(workdir, argv, needle)


@pytest.mark.bad_input
def test_an_unreadable_metadata_yaml_is_one_line(workdir, capsys, monkeypatch):
    import os
    import warnings

    from slipbench.cli import main

    from .test_reliability import tree

    _small_bag(workdir / "b")
    real = os.stat

    def denied(path, *args, **kwargs):  # as a bag directory without search permission is
        if str(path).endswith("metadata.yaml"):
            raise PermissionError(13, "Permission denied", str(path))
        return real(path, *args, **kwargs)

    for argv in (COMMANDS["reference"]("b"), COMMANDS["score"]("b")):
        before = tree(workdir)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            monkeypatch.setattr(os, "stat", denied)
            rc = main([str(a) for a in argv])
            monkeypatch.setattr(os, "stat", real)
        _, err = capsys.readouterr()
        assert rc == 2, err
        assert err.startswith("slipbench: error: ")
        assert err.count("\n") == 1, err
        assert "b/metadata.yaml: cannot read: Permission denied" in err
        assert not caught, [str(w.message) for w in caught]
        assert tree(workdir) == before


@pytest.mark.bad_input
def test_a_directory_of_two_storage_files_is_not_a_bag_and_says_why(workdir, capsys):
    lone = B.the_file(_small_bag(workdir / "b"))
    (workdir / "two").mkdir()
    for name in ("a.mcap", "b.mcap"):
        shutil.copy(lone, workdir / "two" / name)
    needle = (
        "two: not a bag: a directory without metadata.yaml is read as a bag only when it holds "
        "one .mcap/.db3 file, this one holds 2 .mcap/.db3 files (a.mcap, b.mcap); name one of them"
    )
    _check(workdir, capsys, COMMANDS["score"]("two"), 2, needle)
    _check(workdir, capsys, COMMANDS["reference"]("two"), 2, needle)
    from slipbench.bags import open_bag

    assert open_bag("two/a.mcap").topics == {"/odom": ("nav_msgs/msg/Odometry", 20)}


def test_score_of_run_mcap_reads_the_directory_sim_bag_wrote(bagdir, capsys):
    rows = _trace(capsys)
    bag = _bag_of(rows, bagdir / "run", "mcap")  # as `sim --bag run.mcap` writes: run/run.mcap
    assert (bag / "run.mcap").is_file()
    assert not (bagdir / "run.mcap").exists()
    rc, want, err = run_cli(capsys, "score", "run", *TOPICS, "--json")
    assert rc == 0, err
    rc, got, err = run_cli(capsys, "score", "run.mcap", *TOPICS, "--json")
    assert rc == 0, err
    assert json.loads(got)["metrics"] == json.loads(want)["metrics"]
    rc, _, err = run_cli(capsys, "score", "other.mcap", *TOPICS)
    assert rc == 2
    assert "other.mcap: no such bag" in err


def _u64_bag(out):
    """Zero stamps and receive times above int64 (a bag's uint64 ns)."""
    ts = B.typestore()
    msgs = [B.odometry(ts, 0, 0.1 * k, 0.0, 0.0) for k in range(20)]
    received = {"/odom": [2**63 + k * 10**8 for k in range(20)]}
    return B.write_bag(out, {"/odom": ("nav_msgs/msg/Odometry", msgs)}, received=received)


def _huge_bag(out, scale: float = 1e200):
    """Stamped poses of a size no path in metres has (they overflowed the smoothing spline)."""
    ts = B.typestore()
    msgs = [
        B.odometry(ts, 10**18 + k * 10**8, scale * k, scale * math.sin(k), 0.0) for k in range(20)
    ]
    return B.write_bag(out, {"/odom": ("nav_msgs/msg/Odometry", msgs)})


@pytest.mark.bad_input
@pytest.mark.parametrize("command", COMMANDS)
def test_receive_times_beyond_int64_are_one_line(workdir, capsys, command):
    _u64_bag(workdir / "u64")
    needle = "u64: topic /odom: message 1: receive time 9223372036854775808 ns is beyond 2^63 - 1"
    _check(workdir, capsys, COMMANDS[command]("u64"), 2, needle)


@pytest.mark.bad_input
@pytest.mark.parametrize("command", COMMANDS)
def test_poses_too_large_for_metres_are_one_line(workdir, capsys, command):
    _huge_bag(workdir / "huge")
    needle = "huge: topic /odom: message 2: position (x 1e+200, y 8.41471e+199) beyond +-1e+09 m"
    _check(workdir, capsys, COMMANDS[command]("huge"), 2, needle)


@pytest.mark.bad_input
def test_a_csv_path_too_large_for_metres_is_one_line(workdir, capsys):
    rows = "".join(f"{0.1 * k:.1f},{1e200 * k:g},{1e200 * math.sin(k):g}\n" for k in range(20))
    (workdir / "r.csv").write_text("t,x,y\n" + rows)
    data = yaml.safe_load(PAPER_YAML.read_text())
    data["trajectory"] = {"kind": "csv", "path": "r.csv"}
    (workdir / "c.yaml").write_text(yaml.safe_dump(data))
    needle = "r.csv: line 3: position (1e+200, 8.41471e+199) m beyond +-1e+09 m"
    _check(workdir, capsys, ["compare", "c.yaml", "--no-plots"], 2, needle)


@pytest.mark.bad_input
def test_a_long_topic_name_is_quoted_and_cut_in_the_error_line(workdir, capsys):
    long = "/" + "t" * 300
    ts = B.typestore()
    msgs = [B.odometry(ts, 10**18 + k * 10**8, 0.1 * k, 0.0, 0.0) for k in range(3)]
    B.write_bag(workdir / "b", {long: ("nav_msgs/msg/Odometry", msgs)})
    shown = repr(long)[:77] + "..."
    for argv, needle in (
        (["score", "b", "--pose-topic", long], f"b: topic {shown}: 3 messages, at least 4"),
        (["score", "b"], f"no topic '/odom' (--pose-topic); the bag has: {shown} (nav_msgs/"),
        (["score", "b", "--pose-topic", long + "x"], f"b: no topic {shown} (--pose-topic)"),
    ):
        err = _check(workdir, capsys, argv, 2, needle)
        assert long not in err
        assert len(err) < 300, err


@pytest.mark.bad_input
def test_a_topic_scored_against_itself_is_refused(workdir, capsys):
    _small_bag(workdir / "b")
    for argv, needle in (
        (["score", "b", "--pose-topic", "/odom", "--reference-topic", "/odom"],
         "--pose-topic and --reference-topic name the same topic /odom: it would be scored "
         "against itself"),
        (["score", "b", "--slip-topic", "/s", "--slip-estimate-topic", "/s", "--reference-topic",
          "/r"], "--slip-topic and --slip-estimate-topic name the same topic /s"),
        (["compare", "--include-log", "b", "--log-topic", "reference=/odom", "--no-plots"],
         "--pose-topic and --reference-topic name the same topic /odom"),
    ):  # fmt: skip
        _check(workdir, capsys, argv, 2, needle)


@pytest.mark.bad_input
def test_duplicate_joints_are_refused(workdir, capsys):
    from slipbench.bags import reference_table
    from slipbench.errors import ConfigError

    ts = B.typestore()
    names = ["right_wheel", "left_wheel"]
    msgs = [B.joint_state(ts, 10**18 + k * 10**8, names, [1.0, 2.0]) for k in range(10)]
    B.write_bag(workdir / "j", {"/js": ("sensor_msgs/msg/JointState", msgs)})
    data = yaml.safe_load(PAPER_YAML.read_text())
    data["trajectory"] = {"kind": "rosbag", "path": "j", "topic": "/js",
                          "joints": ["right_wheel", "right_wheel"]}  # fmt: skip
    data["robot"]["wheel_radius"] = 0.1
    (workdir / "c.yaml").write_text(yaml.safe_dump(data))
    needle = "trajectory.joints: expected two different joint names [right, left]"
    _check(workdir, capsys, ["compare", "c.yaml", "--no-plots"], 2, needle)
    with pytest.raises(ConfigError, match=r"two different joint names"):
        reference_table(workdir / "j", "/js", joints=("left_wheel", "left_wheel"), wheel_radius=1)


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("option", "needle"),
    [
        (
            ["--log-topic", "pose=/odom"],
            "--log-topic is for a recorded run: it needs --include-log",
        ),
        (["--log-label", "field"], "--log-label is for a recorded run: it needs --include-log"),
    ],
)
def test_log_options_without_include_log_are_refused(workdir, capsys, option, needle):
    _check(workdir, capsys, ["compare", "--no-plots", *option], 2, needle)
