"""ROS 2 bags of simulated runs (``sim/compare --bag``): the MCAP decoded by an independent
reader (the ``mcap`` and ``mcap-ros2-support`` packages, not rosbags) against the traces, the
SQLite bag read back with rosbags' reader, the batched CDR bytes against rosbags' serializer,
the path and storage rules, and nothing left behind by a failure."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose, assert_array_equal

import slipbench
import slipbench.api as api
from slipbench.bags import bag_target, topic_table, write_bag
from slipbench.bags import write as bagmod
from slipbench.bags.write import stamps_ns
from slipbench.errors import OutputError, UsageError
from slipbench.io import staged_directory

from ..cli.test_reliability import _check
from ..conftest import PAPER_YAML, run_cli

TOPICS = ("odom", "wheel_cmd", "slip_estimate", "slip", "error")
PATH = "nav_msgs/msg/Path"
SHORT = {"trajectory.duration": 3.0}  # 30 steps, 31 samples


@pytest.fixture(scope="module")
def result(paper_gains):
    cfg = api.load_config(PAPER_YAML, SHORT)
    prep = api.prepare(cfg, ["canudas", "adaptive"], source="configs/paper.yaml")
    return api.compare(prep, paper_gains, runs=3, seed=4)


@pytest.fixture(scope="module")
def mcap_bag(result, tmp_path_factory):
    return result.write_bag(tmp_path_factory.mktemp("bags") / "runs.mcap")


def decode_mcap(path: Path) -> dict[str, list]:
    """topic -> [(log_time, message)], decoded by mcap + mcap_ros2 (no rosbags)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, ros in reader.iter_decoded_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append((message.log_time, ros))
    return out


def stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def heading(q) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def wrapped(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def check_run(messages, tr, run, prefix, wheel_base, ns):
    """The five topics of run ``run`` of ``tr`` in decoded ``messages`` equal the traces."""
    child = f"{prefix[1:]}/base_link"
    for name in TOPICS:
        got = messages[f"{prefix}/{name}"]
        assert [t for t, _ in got] == ns.tolist(), name  # receive time = simulated time
        assert [stamp(m) for _, m in got] == ns.tolist(), name
        assert {m.header.frame_id for _, m in got} == {"odom" if name == "odom" else child}
    odom = [m for _, m in messages[f"{prefix}/odom"]]
    assert {m.child_frame_id for m in odom} == {child}
    pose = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in odom])
    assert_array_equal(pose, tr.pose[:, run, :2])
    assert_allclose(
        wrapped(
            [
                heading(m.pose.pose.orientation) - th
                for m, th in zip(odom, tr.pose[:, run, 2], strict=True)
            ]
        ),
        0,
        atol=1e-12,
    )
    assert all(m.pose.pose.position.z == 0 for m in odom)
    twist = np.array([[m.twist.twist.linear.x, m.twist.twist.angular.z] for m in odom])
    v_r, v_l = tr.wheels[:, run, 0], tr.wheels[:, run, 1]
    assert_allclose(twist[:-1, 0], (v_r + v_l) / 2, rtol=1e-15)
    assert_allclose(twist[:-1, 1], (v_r - v_l) / wheel_base, rtol=1e-15)
    assert np.isnan(twist[-1]).all()  # the last sample has no step, as trace.csv's last row

    def xyz(topic):
        return np.array([[m.vector.x, m.vector.y, m.vector.z] for _, m in messages[topic]])

    cmd = xyz(f"{prefix}/wheel_cmd")
    assert_array_equal(cmd[:-1, :2], tr.cmd[:, run])
    assert np.isnan(cmd[-1, :2]).all()
    assert (cmd[:-1, 2] == 0).all()
    assert_array_equal(xyz(f"{prefix}/slip_estimate")[:-1, :2], tr.slip_est[:, run])
    assert_array_equal(xyz(f"{prefix}/slip")[:-1, :2], tr.slip[:, run])
    assert_array_equal(xyz(f"{prefix}/error"), tr.e_true[:, run])


def test_an_independent_mcap_decoder_reads_every_run_as_the_traces(result, mcap_bag):
    assert sorted(p.name for p in mcap_bag.iterdir()) == ["metadata.yaml", "runs.mcap"]
    messages = decode_mcap(mcap_bag / "runs.mcap")
    first = result.traces["canudas"]
    ns = stamps_ns(first.t)
    assert ns[0] == 0
    assert ns[-1] == 3_000_000_000
    b = result.scenario.wheel_base
    expected = {"/metadata", "/reference/odom", "/reference/path", "/tf"}
    for name, tr in result.traces.items():
        for run in range(3):
            prefix = f"/{name}" if run == 0 else f"/{name}/run{run}"
            expected |= {f"{prefix}/{t}" for t in TOPICS}
            check_run(messages, tr, run, prefix, b, ns)
    assert set(messages) == expected

    ref = [m for _, m in messages["/reference/odom"]]
    assert_array_equal(
        [[m.pose.pose.position.x, m.pose.pose.position.y] for m in ref], first.ref_pose[:, :2]
    )
    v = [m.twist.twist.linear.x for m in ref]
    assert_allclose(v[:-1], first.ref_wheels.mean(axis=1), rtol=1e-15)
    [(t_path, path)] = messages["/reference/path"]
    assert t_path == 0
    assert path.header.frame_id == "odom"
    assert [stamp(p) for p in path.poses] == ns.tolist()
    assert_array_equal(
        [[p.pose.position.x, p.pose.position.y] for p in path.poses], first.ref_pose[:, :2]
    )

    tf = [m for _, m in messages["/tf"]]
    assert len(tf) == len(ns)
    assert [t.child_frame_id for t in tf[5].transforms] == [
        "canudas/base_link",
        "adaptive/base_link",
        "reference/base_link",
    ]
    adaptive = result.traces["adaptive"]
    assert_array_equal(
        [m.transforms[1].transform.translation.x for m in tf], adaptive.pose[:, 0, 0]
    )
    assert {t.header.frame_id for m in tf for t in m.transforms} == {"odom"}

    [(t_meta, meta)] = messages["/metadata"]
    body = json.loads(meta.data)
    assert t_meta == 0
    assert body["config"] == "configs/paper.yaml"
    assert body["config_sha256"] == result.prepared.config_sha256
    assert body["seed"] == 4
    assert body["slipbench_version"] == slipbench.__version__
    assert body["controllers"] == ["canudas", "adaptive"]
    assert body["runs_in_bag"] == 3
    assert body["sample_time"] == pytest.approx(0.1)
    assert body["wheel_cmd"] == {"type": "geometry_msgs/msg/Vector3Stamped", "unit": "m/s"}
    assert body["topics"] == topic_table(None)
    info = yaml.safe_load((mcap_bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert json.loads(info["custom_data"]["slipbench.metadata"]) == body
    assert info["custom_data"]["slipbench.config_sha256"] == result.prepared.config_sha256
    assert info["custom_data"]["slipbench.version"] == slipbench.__version__
    assert info["custom_data"]["slipbench.seed"] == "4"
    assert info["storage_identifier"] == "mcap"
    assert info["message_count"] == sum(len(v) for v in messages.values())


def test_the_sqlite_bag_reads_back_with_rosbags(result, tmp_path):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    path = result.write_bag(tmp_path / "runs.db3")
    assert path == tmp_path / "runs"
    assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", "runs.db3"]
    ts = get_typestore(Stores.ROS2_HUMBLE)
    messages: dict[str, list] = {}
    with Reader(path) as reader:
        for conn, t, raw in reader.messages():
            messages.setdefault(conn.topic, []).append((t, ts.deserialize_cdr(raw, conn.msgtype)))
    tr = result.traces["adaptive"]
    ns = stamps_ns(tr.t)
    for run, prefix in ((0, "/adaptive"), (2, "/adaptive/run2")):
        check_run(messages, tr, run, prefix, result.scenario.wheel_base, ns)
    assert len(messages) == 4 + 2 * 3 * len(TOPICS)


def test_batched_messages_are_the_bytes_of_rosbags_serializer():
    """The template path (one serialized message, value bytes overwritten for every sample)
    gives byte for byte what rosbags' serializer makes of each message."""
    from rosbags.typesys import Stores, get_typestore

    m = bagmod._Messages(get_typestore(Stores.ROS2_HUMBLE))
    rng = np.random.default_rng(1)
    ns = np.array([0, 100_000_000, 2_999_999_999, 61_000_000_001])
    cases = [
        (m.odometry("a/base_link"), "nav_msgs/msg/Odometry", 6),
        (m.vector3("a/base_link", 2), "geometry_msgs/msg/Vector3Stamped", 2),
        (m.vector3("a/run3/base_link", 3), "geometry_msgs/msg/Vector3Stamped", 3),
        (m.joint_state("a/base_link"), "sensor_msgs/msg/JointState", 2),
        (m.tf(["a/base_link", "reference/base_link"]), "tf2_msgs/msg/TFMessage", 8),
    ]
    for layout, msgtype, n in cases:
        values = rng.standard_normal((len(ns), n))
        values[2, 0] = np.nan
        packed = layout.pack(ns, values)
        for k, raw in enumerate(packed):
            sec, nsec = divmod(int(ns[k]), 1_000_000_000)
            msg = layout_message(m, msgtype, sec, nsec, values[k])
            assert raw == m.serialize(msg, msgtype), (msgtype, k)
    # the one Path of every sample, built from templates too (no message object per pose)
    g = m.t
    for n in (0, 1, 2, 4):
        values = rng.standard_normal((n, 4))
        poses = [
            g["geometry_msgs/msg/PoseStamped"](
                m.stamp(*divmod(int(ns[k]), 1_000_000_000), "odom"), m.pose(*values[k])
            )
            for k in range(n)
        ]
        sec, nsec = divmod(int(ns[0]), 1_000_000_000) if n else (0, 0)
        want = m.serialize(g["nav_msgs/msg/Path"](m.stamp(sec, nsec, "odom"), poses), PATH)
        assert m.path(ns[:n], values) == want, n


def _odometry(m, sec, nsec, v):
    g = m.t
    vec = g["geometry_msgs/msg/Vector3"]
    return g["nav_msgs/msg/Odometry"](
        m.stamp(sec, nsec, "odom"),
        "a/base_link",
        g["geometry_msgs/msg/PoseWithCovariance"](m.pose(*v[:4]), np.zeros(36)),
        g["geometry_msgs/msg/TwistWithCovariance"](
            g["geometry_msgs/msg/Twist"](vec(v[4], 0.0, 0.0), vec(0.0, 0.0, v[5])), np.zeros(36)
        ),
    )


def layout_message(m, msgtype, sec, nsec, v):
    """The message of ``msgtype`` with values ``v``, built object by object."""
    g = m.t
    if msgtype == "nav_msgs/msg/Odometry":
        return _odometry(m, sec, nsec, v)
    if msgtype == "geometry_msgs/msg/Vector3Stamped":
        frame = "a/base_link" if len(v) == 2 else "a/run3/base_link"
        xyz = [*v, 0.0][:3]
        return g[msgtype](m.stamp(sec, nsec, frame), g["geometry_msgs/msg/Vector3"](*xyz))
    if msgtype == "sensor_msgs/msg/JointState":
        return g[msgtype](
            m.stamp(sec, nsec, "a/base_link"),
            ["right_wheel", "left_wheel"],
            np.zeros(0),
            np.array(v),
            np.zeros(0),
        )
    return m.transforms(["a/base_link", "reference/base_link"], sec, nsec, np.reshape(v, (2, 4)))


def test_wheel_cmd_is_a_joint_state_in_rad_per_s_with_a_wheel_radius(result, tmp_path):
    tr = result.traces["adaptive"]
    meta = write_bag(
        tmp_path / "r",
        {"adaptive": tr},
        wheel_base=result.scenario.wheel_base,
        metadata={"seed": 1},
        wheel_radius=0.25,
        runs=1,
    )
    assert meta["wheel_cmd"] == {"type": "sensor_msgs/msg/JointState", "unit": "rad/s"}
    assert meta["runs_in_bag"] == 1
    messages = decode_mcap(tmp_path / "r" / "r.mcap")
    assert "/adaptive/run1/odom" not in messages
    joints = [m for _, m in messages["/adaptive/wheel_cmd"]]
    assert {tuple(m.name) for m in joints} == {("right_wheel", "left_wheel")}
    assert all(len(m.position) == 0 and len(m.effort) == 0 for m in joints)
    velocity = np.array([list(m.velocity) for m in joints])
    assert_allclose(velocity[:-1], tr.cmd[:, 0] / 0.25, rtol=1e-15)
    assert np.isnan(velocity[-1]).all()
    assert json.loads(messages["/metadata"][0][1].data)["wheel_radius"] == 0.25


def test_a_diverged_robot_leaves_tf_but_keeps_its_nan_odometry(result, tmp_path):
    """After a divergence the traces are NaN: odom carries them as they are, /tf leaves that
    robot out of the sample (a viewer cannot place a NaN frame)."""
    from dataclasses import replace

    tr = result.traces["canudas"]
    pose = tr.pose.copy()
    pose[20:, 0] = np.nan
    write_bag(
        tmp_path / "d",
        {"canudas": replace(tr, pose=pose), "adaptive": result.traces["adaptive"]},
        wheel_base=result.scenario.wheel_base,
        metadata={},
        runs=1,
    )
    messages = decode_mcap(tmp_path / "d" / "d.mcap")
    tf = [m for _, m in messages["/tf"]]
    assert tf[19].transforms[0].child_frame_id == "canudas/base_link"
    assert [t.child_frame_id for t in tf[20].transforms] == [
        "adaptive/base_link",
        "reference/base_link",
    ]
    assert stamp(tf[20].transforms[0]) == 2_000_000_000
    odom = [m for _, m in messages["/canudas/odom"]]
    assert math.isnan(odom[25].pose.pose.position.x)
    assert odom[19].pose.pose.position.x == pose[19, 0, 0]


def test_bag_target_names_the_directory_and_the_storage(tmp_path):
    assert bag_target(tmp_path / "a.mcap") == (tmp_path / "a", "mcap")
    assert bag_target(tmp_path / "a.DB3") == (tmp_path / "a", "sqlite3")
    assert bag_target(tmp_path / "a") == (tmp_path / "a", "mcap")
    assert bag_target(tmp_path / "a", "sqlite3") == (tmp_path / "a", "sqlite3")
    assert bag_target(tmp_path / "a.v2") == (tmp_path / "a.v2", "mcap")
    with pytest.raises(
        UsageError, match=r"a \.mcap name with --bag-storage sqlite3; name it a\.db3"
    ):
        bag_target(tmp_path / "a.mcap", "sqlite3")
    with pytest.raises(UsageError, match="expected one of mcap, sqlite3"):
        bag_target(tmp_path / "a", "rosbag1")
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="exists and is not a directory"):
        bag_target(tmp_path / "file", force=True)
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "metadata.yaml").write_text("")
    with pytest.raises(OutputError, match=r"exists already \(give --force to replace it\)"):
        bag_target(tmp_path / "bag.mcap")
    assert bag_target(tmp_path / "bag.mcap", force=True) == (tmp_path / "bag", "mcap")
    (tmp_path / "bag" / "sub").mkdir()  # not what a rosbag2 writer makes: --force refuses
    with pytest.raises(OutputError, match="not a rosbag2; not replacing it"):
        bag_target(tmp_path / "bag.mcap", force=True)
    with pytest.raises(OutputError, match="not a rosbag2"):
        bag_target(tmp_path, force=True)


def test_force_replaces_a_bag_and_a_failure_leaves_the_old_one(result, tmp_path, monkeypatch):
    path = result.write_bag(tmp_path / "b.mcap")
    before = (path / "b.mcap").read_bytes()
    with pytest.raises(OutputError, match="exists already"):
        result.write_bag(tmp_path / "b.mcap")

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(bagmod, "_writer", broken)
    with pytest.raises(OSError, match="No space left"):
        result.write_bag(tmp_path / "b.mcap", force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]  # no stage left
    assert (path / "b.mcap").read_bytes() == before
    monkeypatch.undo()
    assert result.write_bag(tmp_path / "b", storage="sqlite3", force=True) == path
    assert sorted(p.name for p in path.iterdir()) == ["b.db3", "metadata.yaml"]


def test_a_failed_write_leaves_no_directory_and_no_stage(tmp_path):
    target = tmp_path / "new" / "deeper" / "bag"

    def half_written():
        with staged_directory(target) as stage:
            stage.mkdir()
            (stage / "bag.mcap").write_bytes(b"half")
            raise RuntimeError

    with pytest.raises(RuntimeError):
        half_written()
    assert list(tmp_path.iterdir()) == []  # the parents it created are gone too
    (tmp_path / "afile").write_text("")
    with (
        pytest.raises(OutputError, match="afile is a file, not a directory"),
        staged_directory(tmp_path / "afile" / "bag"),
    ):
        pass
    with pytest.raises(OutputError, match="cannot replace"), staged_directory(target):
        pass  # the writer wrote nothing: nothing to publish, nothing left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


# -- the CLI --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def gains_file(paper_gains, tmp_path_factory):
    return paper_gains.save(tmp_path_factory.mktemp("gains") / "paper.h5")


QUICK = ("--set", "trajectory.duration=2", "--no-plots", "--no-html")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sim_bag_holds_the_rows_of_trace_csv(workdir, capsys, gains_file, storage):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    suffix = ".mcap" if storage == "mcap" else ".db3"
    rc, out, err = run_cli(
        capsys, "sim", "--gains", gains_file, "--bag", f"bags/one{suffix}", "--out", "o", *QUICK
    )
    assert rc == 0, err
    bag = workdir / "bags" / "one"
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", f"one{suffix}"]
    assert f"bag:    bags/one/ (rosbag2, {storage}, " in out
    assert f"open bags/one/one{suffix} in Foxglove" in out
    with open(workdir / "o" / "trace.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    ts = get_typestore(Stores.ROS2_HUMBLE)
    messages: dict[str, list] = {}
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            messages.setdefault(conn.topic, []).append(ts.deserialize_cdr(raw, conn.msgtype))
    assert set(messages) == {"/metadata", "/reference/odom", "/reference/path", "/tf"} | {
        f"/adaptive/{t}" for t in TOPICS
    }
    odom, cmd = messages["/adaptive/odom"], messages["/adaptive/wheel_cmd"]
    assert len(odom) == len(rows) == 21
    for row, o, c in zip(rows, odom, cmd, strict=True):
        assert stamp(o) == round(float(row["t"]) * 1e9)
        assert o.pose.pose.position.x == pytest.approx(float(row["x"]), rel=1e-9, abs=1e-12)
        assert wrapped(heading(o.pose.pose.orientation) - float(row["theta"])) == pytest.approx(
            0, abs=1e-9
        )
        v = (float(row["v_r"]) + float(row["v_l"])) / 2
        assert o.twist.twist.linear.x == pytest.approx(v, rel=1e-9, nan_ok=True)
        assert c.vector.x == pytest.approx(float(row["v_r_cmd"]), rel=1e-9, nan_ok=True)
    meta = json.loads(messages["/metadata"][0].data)
    assert meta["controllers"] == ["adaptive"]
    assert meta["runs_in_bag"] == 1


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_compare_bag_holds_every_kept_run(workdir, capsys, gains_file, storage):
    args = (
        "compare",
        "--gains",
        gains_file,
        "--runs",
        2,
        "--controllers",
        "canudas,adaptive",
        "--bag",
        "b",
        "--bag-storage",
        storage,
        "--out",
        "o",
        "--json",
        *QUICK,
    )
    rc, out, err = run_cli(capsys, *args)
    assert rc == 0, err
    assert json.loads(out)["bag"] == "b"
    info = yaml.safe_load((workdir / "b" / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == storage
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert counts["/adaptive/run1/error"] == counts["/canudas/odom"] == 21
    assert counts["/reference/path"] == counts["/metadata"] == 1
    assert len(counts) == 4 + 2 * 2 * len(TOPICS)
    # an existing bag is refused before anything runs: the outputs are not touched
    before = (workdir / "o" / "metrics.json").stat().st_mtime_ns
    rc, out, err = run_cli(capsys, *args)
    assert rc == 2
    assert err.strip() == "slipbench: error: --bag: b exists already (give --force to replace it)"
    assert (workdir / "o" / "metrics.json").stat().st_mtime_ns == before
    rc, out, err = run_cli(capsys, *args, "--force")
    assert rc == 0, err


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--bag", "afile/b.mcap"), "cannot write afile/b: afile is a file, not a directory"),
        (("--bag", "afile"), "--bag: afile exists and is not a directory"),
        (("--bag", "b.mcap", "--bag-storage", "sqlite3"), "a .mcap name with --bag-storage"),
        (("--bag", "b", "--bag-storage", "ros1"), "--bag-storage 'ros1': expected one of"),
        (("--bag-storage", "mcap"), "--bag-storage needs --bag"),
        (("--force",), "--force needs --bag"),
    ],
)
def test_bad_bag_options_write_nothing(workdir, capsys, gains_file, args, message):
    (workdir / "afile").write_text("")
    rc, _, err = run_cli(capsys, "sim", "--gains", gains_file, "--out", "o", *QUICK, *args)
    assert rc == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert not (workdir / "o").exists()
    assert sorted(p.name for p in workdir.iterdir()) == ["afile", "configs"]


@pytest.mark.fault
def test_a_bag_that_fails_while_written_leaves_no_outputs(workdir, capsys, gains_file, monkeypatch):
    def broken(path, storage):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(bagmod, "_writer", broken)
    rc, _, err = run_cli(
        capsys, "sim", "--gains", gains_file, "--out", "o", "--bag", "b.mcap", *QUICK
    )
    assert rc == 2
    assert err.strip() == "slipbench: error: cannot write the bag b: No space left on device"
    assert sorted(p.name for p in workdir.iterdir()) == ["configs"]  # no o/, no b/, no stage


# -- issue 36: bounded memory, outputs checked first, no overflow ------------------------------


def _long(tr, steps: int):
    """``tr`` repeated to ``steps`` steps (its arrays resized along time)."""
    from dataclasses import fields, replace

    n = tr.steps
    changed = {}
    for f in fields(tr):
        v = getattr(tr, f.name)
        if isinstance(v, np.ndarray) and v.ndim and v.shape[0] in (n, n + 1):
            changed[f.name] = np.resize(v, (steps + v.shape[0] - n, *v.shape[1:]))
    changed["t"] = np.arange(steps + 1) * 0.1
    return replace(tr, **changed)


@pytest.mark.bad_input
def test_the_bag_writer_streams_its_messages_in_bounded_memory(result, tmp_path, monkeypatch):
    """The messages are built a chunk of samples at a time: writing 4000 samples peaks at a
    few MB above the traces (all messages at once took 4 KB a sample, 3.5 GB for the 10^6
    samples of one sim run), and the bag is the same whatever the chunk."""
    import tracemalloc

    tr = _long(result.traces["adaptive"], 4000)
    b = result.scenario.wheel_base
    monkeypatch.setattr(bagmod, "CHUNK_BYTES", 2**18, raising=False)
    tracemalloc.start()
    try:
        write_bag(tmp_path / "long", {"adaptive": tr}, wheel_base=b, metadata={}, runs=1)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 8e6, f"{peak / 1e6:.1f} MB"
    monkeypatch.setattr(bagmod, "CHUNK_BYTES", 3000)  # a few samples a chunk
    short = {"canudas": result.traces["canudas"], "adaptive": result.traces["adaptive"]}
    write_bag(tmp_path / "small", short, wheel_base=b, metadata={}, wheel_radius=0.2)
    monkeypatch.undo()
    write_bag(tmp_path / "whole", short, wheel_base=b, metadata={}, wheel_radius=0.2)
    assert decode_raw(tmp_path / "small") == decode_raw(tmp_path / "whole")


def decode_raw(path: Path) -> list:
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


@pytest.mark.bad_input
@pytest.mark.parametrize("radius", ["1e-308", "1e308"])
def test_a_wheel_radius_beyond_float_range_is_refused_before_simulating(
    workdir, capsys, gains_file, radius
):
    argv = ["compare", "--gains", gains_file, "--runs", 2, "--out", "o", "--bag", "b", *QUICK]
    needle = f"--bag with robot.wheel_radius {float(radius):g} m: its wheel_cmd in rad/s"
    _check(workdir, capsys, [*argv, "--set", f"robot.wheel_radius={radius}"], 2, needle)


@pytest.mark.bad_input
def test_a_command_overflowing_rad_per_s_leaves_nothing(result, tmp_path):
    with pytest.raises(OutputError, match=r"overflows a float64 in rad/s"):
        write_bag(tmp_path / "b", result.traces, wheel_base=0.5, metadata={}, wheel_radius=1e-310)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("out", "bag", "what"),
    [("D", "D.mcap", "is"), ("D", "D", "is"), ("D/sub", "D.db3", "holds"), ("./D", "D", "is")],
)
def test_a_bag_in_the_place_of_the_outputs_is_refused_before_simulating(
    workdir, capsys, gains_file, monkeypatch, out, bag, what
):
    def no_simulation(*args, **kwargs):
        raise AssertionError("simulated before the outputs were checked")

    monkeypatch.setattr(api, "compare", no_simulation)
    for command in ("compare", "sim"):
        argv = [command, "--gains", gains_file, "--out", out, "--bag", bag, *QUICK]
        needle = f"which {what} the output directory --out {Path(out)}; name them apart"
        _check(workdir, capsys, argv, 2, needle)


@pytest.mark.fault
@pytest.mark.parametrize("renameat2", [True, False], ids=["renameat2", "mkdir-claim"])
def test_a_bag_another_run_published_meanwhile_is_never_replaced(tmp_path, monkeypatch, renameat2):
    import slipbench.io as io

    if not renameat2:
        monkeypatch.setattr(io, "_renameat2", lambda: None)
    target = tmp_path / "bag"

    def racing():
        with staged_directory(target) as stage:
            stage.mkdir()
            (stage / "bag.mcap").write_text("mine")
            target.mkdir()  # the other run, started at the same time, published first
            (target / "bag.mcap").write_text("theirs")

    with pytest.raises(OutputError, match=r"bag: appeared while this run wrote it \(another run"):
        racing()
    assert (target / "bag.mcap").read_text() == "theirs"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]  # no stage left
    with staged_directory(tmp_path / "new") as stage:  # a free place: published
        stage.mkdir()
        (stage / "new.mcap").write_text("mine")
    assert (tmp_path / "new" / "new.mcap").read_text() == "mine"


@pytest.mark.fault
def test_two_runs_into_one_new_bag_the_second_fails_and_writes_nothing(
    workdir, capsys, gains_file, monkeypatch
):
    real = bagmod._write

    def meanwhile(path, *args, **kwargs):  # the other run publishes while this one writes
        (workdir / "b").mkdir()
        (workdir / "b" / "metadata.yaml").write_text("the other run's bag")
        return real(path, *args, **kwargs)

    monkeypatch.setattr(bagmod, "_write", meanwhile)
    rc, _, err = run_cli(
        capsys, "sim", "--gains", gains_file, "--out", "o", "--bag", "b.mcap", *QUICK
    )
    assert rc == 2, err
    assert err.strip() == (
        "slipbench: error: b: appeared while this run wrote it (another run?); it was left as it "
        "is (give --force to replace it)"
    )
    assert (workdir / "b" / "metadata.yaml").read_text() == "the other run's bag"
    assert sorted(p.name for p in workdir.iterdir()) == ["b", "configs"]  # no o/, no stage
