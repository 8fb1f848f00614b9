"""ROS 2 bags as references and logs: the reader of slipbench.bags.read on bags the
tests write with rosbags' own writer (MCAP and SQLite storage, ROS 2 Humble and Jazzy types)."""

from __future__ import annotations

import math
import os
import shutil

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from slipbench.bags import LogTopics, is_bag, log_table, open_bag, reference_table
from slipbench.bags import read as bagread
from slipbench.closedloop.recorded import parse_table, reference_from_table
from slipbench.config import config_sha256, dump_yaml, load_config
from slipbench.errors import ConfigError
from slipbench.experiments.prepare import prepare

from ..conftest import PAPER_YAML
from . import fixtures as B

EPOCH = 1_700_000_000 * 10**9  # a bag recorded on a real clock: large stamps
STEP = 10**8  # 10 Hz
BOTH = pytest.mark.parametrize(
    ("storage", "store"),
    [("mcap", "humble"), ("sqlite3", "humble"), ("mcap", "jazzy"), ("sqlite3", "jazzy")],
)


def _circle(n: int = 301, radius: float = 2.0, speed: float = 0.9, noise: float = 0.0):
    """Poses of a circle driven counter-clockwise from the origin, heading 0, and the twist."""
    t = np.arange(n) * 0.1
    a = speed * t / radius
    rng = np.random.default_rng(1)
    x = radius * np.sin(a) + noise * rng.standard_normal(n)
    y = radius - radius * np.cos(a) + noise * rng.standard_normal(n)
    return x, y, a, np.full(n, speed), np.full(n, speed / radius)


def _odom_bag(path, storage="mcap", store="humble", n=301, noise=0.0, stamps=None, **extra):
    ts = B.typestore(store)
    x, y, th, v, w = _circle(n, noise=noise)
    ns = [EPOCH + k * STEP for k in range(n)] if stamps is None else stamps
    msgs = [B.odometry(ts, ns[k], x[k], y[k], th[k], v[k], w[k]) for k in range(n)]
    topics = {"/odom": ("nav_msgs/msg/Odometry", msgs)}
    for topic, value in extra.items():
        topics[topic.replace("__", "/")] = value(ts, ns)
    return B.write_bag(path, topics, storage=storage, store=store), (x, y, th, v, w, ns)


# ------------------------------------------------------------------------------ bag files


@BOTH
def test_pose_types_read_with_heading_from_the_quaternion_unwrapped(tmp_path, storage, store):
    ts = B.typestore(store)
    n = 40
    th = np.linspace(-3.0, 9.0, n)  # more than a turn: the heading is unwrapped
    ns = [EPOCH + k * STEP for k in range(n)]
    xs, ys = np.cos(th), 2 * np.sin(th)
    topics = {
        "/odom": (
            "nav_msgs/msg/Odometry",
            [B.odometry(ts, ns[k], xs[k], ys[k], th[k], 0.3, -0.2) for k in range(n)],
        ),
        "/pose": (
            "geometry_msgs/msg/PoseStamped",
            [B.pose_stamped(ts, ns[k], xs[k], ys[k], th[k]) for k in range(n)],
        ),
        "/amcl_pose": (
            "geometry_msgs/msg/PoseWithCovarianceStamped",
            [B.pose_cov(ts, ns[k], xs[k], ys[k], th[k]) for k in range(n)],
        ),
    }
    bag = open_bag(B.write_bag(tmp_path / "b", topics, storage=storage, store=store))
    assert bag.topics["/amcl_pose"] == ("geometry_msgs/msg/PoseWithCovarianceStamped", n)
    for topic in topics:
        s = bag.series(topic)
        assert_array_equal(s.t_ns, ns)
        assert_array_equal(s.values["x"], xs)
        assert_array_equal(s.values["y"], ys)
        assert_allclose(s.values["theta"], th, rtol=0, atol=1e-12)
    assert_allclose(bag.series("/odom").values["v"], 0.3)
    assert_allclose(bag.series("/odom").values["omega"], -0.2)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_lone_storage_file_and_a_directory_without_metadata_read_as_the_bag(tmp_path, storage):
    bag_dir, (x, *_rest) = _odom_bag(tmp_path / "b", storage, n=20)
    lone = B.the_file(bag_dir)
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(lone, alone / lone.name)
    for p in (bag_dir, lone, alone, alone / lone.name):
        assert is_bag(p)
        table = reference_table(p, "/odom")
        assert_array_equal(table.columns["x"], x)
    assert not is_bag(tmp_path / "log.csv")
    assert not is_bag(tmp_path)  # a directory of two bags is not one


def test_a_bag_is_opened_once_while_unchanged(tmp_path):
    path, _ = _odom_bag(tmp_path / "b", n=10)
    first = open_bag(path)
    assert open_bag(path) is first
    first.series("/odom")
    assert "/odom" in first._decoded  # decoded once, kept
    f = B.the_file(path)
    st = f.stat()
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert open_bag(path) is not first  # changed: read again


# ----------------------------------------------------------------------- references


def _csv_of(table_t, xs, ys) -> str:
    return "t,x,y\n" + "".join(
        f"{float(t)!r},{float(x)!r},{float(y)!r}\n" for t, x, y in zip(table_t, xs, ys, strict=True)
    )


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_reference_gives_the_wheel_speeds_of_the_equivalent_csv(tmp_path, storage):
    path, (x, y, *_r, ns) = _odom_bag(tmp_path / "b", storage, noise=0.002)
    t = (np.asarray(ns) - ns[0]) * 1e-9
    (tmp_path / "r.csv").write_text(_csv_of(t, x, y))
    bag_cfg = load_config(
        PAPER_YAML, {"trajectory": {"kind": "rosbag", "path": str(path), "topic": "/odom"}}
    )
    csv_cfg = load_config(
        PAPER_YAML, {"trajectory": {"kind": "csv", "path": str(tmp_path / "r.csv")}}
    )
    a, b = prepare(bag_cfg).scenario, prepare(csv_cfg).scenario
    assert a.steps == b.steps == 300
    assert_allclose(a.ref_wheels, b.ref_wheels, rtol=0, atol=1e-12)
    assert_allclose(a.ref_poses, b.ref_poses, rtol=0, atol=1e-12)
    # and it is the circle: speed 0.9 m/s, turn rate 0.45 rad/s
    assert_allclose(a.ref_wheels.mean(axis=0), [0.9 + 0.1125, 0.9 - 0.1125], atol=2e-3)


def test_a_joint_state_reference_is_velocity_times_wheel_radius(tmp_path):
    ts = B.typestore("jazzy")
    n, r = 200, 0.05
    ns = [EPOCH + k * STEP for k in range(n)]
    right = 20 + 2 * np.sin(np.arange(n) / 15)
    left = 16 + 2 * np.cos(np.arange(n) / 11)
    # the joint order changes from message to message: read by name
    msgs = [
        B.joint_state(ts, ns[k], ["caster", "wheel_r", "wheel_l"], [9.0, right[k], left[k]])
        if k % 2
        else B.joint_state(ts, ns[k], ["wheel_l", "wheel_r"], [left[k], right[k]])
        for k in range(n)
    ]
    path = B.write_bag(
        tmp_path / "j", {"/joint_states": ("sensor_msgs/msg/JointState", msgs)}, store="jazzy"
    )
    section = {
        "kind": "rosbag",
        "path": str(path),
        "topic": "/joint_states",
        "joints": ["wheel_r", "wheel_l"],
    }
    cfg = load_config(PAPER_YAML, {"trajectory": section, "robot.wheel_radius": r})
    t = (np.asarray(ns) - ns[0]) * 1e-9
    csv = "t,v_r_ref,v_l_ref\n" + "".join(
        f"{float(a)!r},{float(b * r)!r},{float(c * r)!r}\n"
        for a, b, c in zip(t, right, left, strict=True)
    )
    grid = np.arange(150) * 0.1
    want = reference_from_table(parse_table(csv, "mem.csv"), grid, 0.5)
    got = reference_from_table(
        reference_table(path, "/joint_states", joints=("wheel_r", "wheel_l"), wheel_radius=r),
        grid,
        0.5,
    )
    assert_allclose(got, want, rtol=0, atol=1e-12)
    assert_allclose(prepare(cfg).scenario.ref_wheels[:150], want, rtol=0, atol=1e-12)
    # without the radius: one line naming the key
    with pytest.raises(ConfigError, match=r"set robot\.wheel_radius"):
        prepare(load_config(PAPER_YAML, {"trajectory": section}))
    bad = {**section, "joints": ["wheel_r", "front_left"]}
    with pytest.raises(ConfigError, match=r"message 1: no joint 'front_left'.*its joints: wheel_l"):
        prepare(load_config(PAPER_YAML, {"trajectory": bad, "robot.wheel_radius": r}))


def test_the_default_joints_are_the_first_two_and_a_reversed_looking_order_is_noted(tmp_path):
    ts = B.typestore()
    ns = [EPOCH + k * STEP for k in range(10)]
    msgs = [
        B.joint_state(ts, s, ["left_wheel_joint", "right_wheel_joint"], [10.0, 12.0]) for s in ns
    ]
    path = B.write_bag(tmp_path / "j", {"/js": ("sensor_msgs/msg/JointState", msgs)})
    table = reference_table(path, "/js", wheel_radius=0.1)
    assert_allclose(table.columns["v_r_ref"], 1.0)  # the first joint is read as the right one
    (note,) = bagread.reference_notes(path, "/js")
    assert "left_wheel_joint, right_wheel_joint: read as right, left" in note
    assert (
        bagread.reference_notes(path, "/js", joints=("right_wheel_joint", "left_wheel_joint")) == ()
    )


def test_a_path_by_its_stamps_or_by_arc_length_and_the_last_of_several(tmp_path):
    ts = B.typestore()
    n = 60
    x, y, th, *_ = _circle(n)
    ns = [EPOCH + k * 2 * STEP for k in range(n)]  # 5 Hz
    unstamped = B.path(ts, EPOCH, [0] * n, x, y, th)
    stamped = B.path(ts, EPOCH + 1, ns, x, y, th)
    path = B.write_bag(
        tmp_path / "p",
        {
            "/plan": ("nav_msgs/msg/Path", [unstamped, stamped]),
            "/plan_raw": ("nav_msgs/msg/Path", [unstamped]),
        },
    )
    table = reference_table(path, "/plan")
    assert table.row_name == "pose"
    assert_allclose(table.columns["t"], np.arange(n) * 0.2, atol=1e-12)
    (note,) = bagread.reference_notes(path, "/plan")
    assert "2 Path messages: the last one is the reference" in note
    with pytest.raises(ConfigError, match=r"every pose stamp is zero: set trajectory\.speed"):
        reference_table(path, "/plan_raw")
    timed = reference_table(path, "/plan_raw", speed=0.5)
    arc = np.concatenate([[0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    assert_allclose(timed.columns["t"], arc / 0.5, atol=1e-9)
    with pytest.raises(ConfigError, match=r"trajectory\.speed times a nav_msgs/msg/Path"):
        reference_table(_odom_bag(tmp_path / "o", n=10)[0], "/odom", speed=1.0)


def test_zero_stamps_fall_back_to_the_receive_time_and_say_so(tmp_path):
    n = 30
    received = [EPOCH + k * STEP for k in range(n)]
    path, _ = _odom_bag(tmp_path / "b", n=n, stamps=[0] * n)
    shutil.rmtree(path)
    ts = B.typestore()
    x, y, th, v, w = _circle(n)
    msgs = [B.odometry(ts, 0, x[k], y[k], th[k], v[k], w[k]) for k in range(n)]
    B.write_bag(path, {"/odom": ("nav_msgs/msg/Odometry", msgs)}, received={"/odom": received})
    table = reference_table(path, "/odom")
    assert_allclose(table.columns["t"], np.arange(n) * 0.1, atol=1e-12)
    (note,) = bagread.reference_notes(path, "/odom")
    assert "every header stamp is zero: the bag's receive times are used" in note
    section = {"kind": "rosbag", "path": str(path), "topic": "/odom"}
    assert prepare(load_config(PAPER_YAML, {"trajectory": section})).notes == (note,)


def test_start_and_duration_cut_a_window(tmp_path):
    path, (x, *_r) = _odom_bag(tmp_path / "b", n=101)
    table = reference_table(path, "/odom", start=2.0, duration=5.0)
    assert table.rows == 51
    assert_allclose(table.columns["t"][[0, -1]], [0.0, 5.0], atol=1e-12)
    assert_array_equal(table.columns["x"], x[20:71])
    assert table.lines[0] == 21  # message numbers of the window
    section = {"kind": "rosbag", "path": str(path), "topic": "/odom", "start": 2.0}
    prep = prepare(load_config(PAPER_YAML, {"trajectory": {**section, "duration": 5.0}}))
    assert prep.scenario.steps == 50
    assert prepare(load_config(PAPER_YAML, {"trajectory": section})).scenario.steps == 80
    with pytest.raises(ConfigError, match=r"start \+ duration = 12 s is longer than the topic"):
        reference_table(path, "/odom", start=2.0, duration=10.0)
    with pytest.raises(ConfigError, match=r"3 messages in the window"):
        reference_table(path, "/odom", start=9.8)


# ------------------------------------------------------------------------------- logs


def test_a_log_takes_pose_twist_commands_and_slips_on_the_pose_times(tmp_path):
    n, b = 50, 0.5

    def cmd_vel(ts, ns):  # a Twist has no header: its receive time, at 5 Hz, offset
        return (
            "geometry_msgs/msg/Twist",
            [B.twist(ts, 0, 0.1 * k, 0.01 * k) for k in range(n // 2)],
        )

    def slip(ts, ns):
        return (
            "geometry_msgs/msg/Vector3Stamped",
            [B.vector3(ts, ns[k], 0.1 + 0.001 * k, 0.2) for k in range(n)],
        )

    received = {"/cmd_vel": [EPOCH + 50 * 10**6 + 2 * k * STEP for k in range(n // 2)]}
    path, (x, y, th, v, w, ns) = _odom_bag(tmp_path / "b", n=n, __cmd_vel=cmd_vel, __slip=slip)
    shutil.rmtree(path)
    ts = B.typestore()
    topics = {
        "/odom": (
            "nav_msgs/msg/Odometry",
            [B.odometry(ts, ns[k], x[k], y[k], th[k], v[k], w[k]) for k in range(n)],
        ),
        "/cmd_vel": cmd_vel(ts, ns),
        "/slip": slip(ts, ns),
    }
    B.write_bag(path, topics, received=received)
    ref = np.zeros((n, 3))
    table = log_table(path, LogTopics(slip="/slip"), wheel_base=b, reference=lambda t: ref)
    c = table.columns
    assert table.row_name == "message"
    assert table.rows == n
    assert_allclose(c["t"], np.arange(n) * 0.1, atol=1e-12)
    assert_allclose(c["v_r"], v + b * w / 2)
    assert_allclose(c["v_l"], v - b * w / 2)
    # /cmd_vel found by default; held: the command received at or before each pose
    assert np.isnan(c["v_r_cmd"][0])  # no command yet at the first pose
    k = np.arange(1, n)
    held = (k - 1) // 2
    assert_allclose(c["v_r_cmd"][1:], 0.1 * held + b * 0.01 * held / 2)
    assert_allclose(c["v_l_cmd"][1:], 0.1 * held - b * 0.01 * held / 2)
    assert_allclose(c["i_r"], 0.1 + 0.001 * np.arange(n))
    assert "i_r_est" not in c


def test_a_reference_topic_is_interpolated_and_poses_outside_it_left_out(tmp_path):
    n = 40
    ts = B.typestore()
    x, y, th, v, w = _circle(n)
    ns = [EPOCH + k * STEP for k in range(n)]
    ref_ns = [EPOCH + 5 * STEP + 2 * k * STEP + STEP // 2 for k in range(12)]
    refx = np.arange(12.0)
    topics = {
        "/odom": (
            "nav_msgs/msg/Odometry",
            [B.odometry(ts, ns[k], x[k], y[k], th[k], v[k], w[k]) for k in range(n)],
        ),
        "/ref": (
            "geometry_msgs/msg/PoseStamped",
            [B.pose_stamped(ts, ref_ns[k], refx[k], 0.0, 0.0) for k in range(12)],
        ),
    }
    path = B.write_bag(tmp_path / "b", topics)
    table = log_table(path, LogTopics(reference="/ref"), wheel_base=0.5)
    first, last = 6, 27  # the poses within [0.55 s, 2.75 s]
    assert table.rows == last - first + 1
    assert_array_equal(table.lines, np.arange(first, last + 1) + 1)
    assert_allclose(table.columns["x"], x[first : last + 1])
    assert_allclose(table.columns["x_ref"], (np.arange(first, last + 1) * 0.1 - 0.55) / 0.2)
    (note,) = table.notes
    assert f"{n - table.rows} of {n} poses lie outside the time of the reference /ref" in note


def test_joint_state_and_vector3_commands(tmp_path):
    n, r = 20, 0.1

    def js(ts, ns):
        return (
            "sensor_msgs/msg/JointState",
            [
                B.joint_state(ts, ns[k], ["right_wheel", "left_wheel"], [10.0, 8.0 + k])
                for k in range(n)
            ],
        )

    def v3(ts, ns):
        return (
            "geometry_msgs/msg/Vector3Stamped",
            [B.vector3(ts, ns[k], 1.0, 0.8 + 0.1 * k) for k in range(n)],
        )

    path, _ = _odom_bag(tmp_path / "b", n=n, __wheel_cmd=js, __v3=v3)
    ref = lambda t: np.zeros((t.size, 3))  # noqa: E731
    table = log_table(
        path, LogTopics(cmd="/wheel_cmd"), wheel_base=0.5, wheel_radius=r, reference=ref
    )
    assert_allclose(table.columns["v_r_cmd"], 1.0)
    assert_allclose(table.columns["v_l_cmd"], (8.0 + np.arange(n)) * r)
    table = log_table(path, LogTopics(cmd="/v3"), wheel_base=0.5, reference=ref)
    assert_allclose(table.columns["v_l_cmd"], 0.8 + 0.1 * np.arange(n))
    with pytest.raises(ConfigError, match=r"topic /wheel_cmd: .*set robot\.wheel_radius"):
        log_table(path, LogTopics(cmd="/wheel_cmd"), wheel_base=0.5, reference=ref)
    with pytest.raises(
        ConfigError,
        match=r"no topic '/cmd' \(--cmd-topic\); the bag has: /odom "
        r"\(nav_msgs/msg/Odometry, 20 messages\), /v3",
    ):
        log_table(path, LogTopics(cmd="/cmd"), wheel_base=0.5, reference=ref)


# ---------------------------------------------------------------------------- bad bags


def _bad(tmp_path, kind: str):
    """A bad bag of ``kind`` and the topic to read: (path, topic)."""
    ts = B.typestore()
    ns = [EPOCH + k * STEP for k in range(10)]
    x, y, th, _v, _w = _circle(10)

    def odo(stamps, xs=x):
        return {
            "/odom": (
                "nav_msgs/msg/Odometry",
                [B.odometry(ts, s, xs[k], y[k], th[k]) for k, s in enumerate(stamps)],
            )
        }

    out = tmp_path / kind
    if kind == "missing":
        return out, "/odom"
    if kind == "empty-file":
        out = tmp_path / "e.mcap"
        out.write_bytes(b"")
        return out, "/odom"
    if kind == "empty-bag":
        return B.write_bag(out, {"/odom": ("nav_msgs/msg/Odometry", [])}), "/odom"
    if kind == "few":
        return B.write_bag(out, odo(ns[:3])), "/odom"
    if kind == "duplicated":
        return B.write_bag(out, odo([*ns[:5], ns[4], *ns[6:]])), "/odom"
    if kind == "backwards":
        return B.write_bag(out, odo([*ns[:5], ns[3], *ns[6:]]), received={"/odom": ns}), "/odom"
    if kind == "nan":
        return B.write_bag(out, odo(ns, np.where(np.arange(10) == 6, np.nan, x))), "/odom"
    if kind == "wrong-type":
        return B.write_bag(
            out,
            {"/odom": ("std_msgs/msg/String", [B.string(ts, 0, "x")] * 5)},
            received={"/odom": ns[:5]},
        ), "/odom"
    if kind == "absent":
        return B.write_bag(out, odo(ns)), "/pose"
    raise AssertionError(kind)


BAD = [
    ("missing", r"no such bag \(expected a rosbag2 bag"),
    ("empty-file", r"empty file, expected a rosbag2 bag"),
    ("empty-bag", r"empty bag \(no messages\)"),
    ("few", r"topic /odom: 3 messages, at least 4 are required"),
    ("duplicated", r"topic /odom: message 6: stamp .* is not after the previous .* \(duplicated"),
    ("backwards", r"topic /odom: message 6: stamp 0\.3 s .* previous 0\.4 s \(decreasing time\)"),
    ("nan", r"topic /odom: message 7: non-finite pose \(x nan, y "),
    ("wrong-type", r"topic /odom is std_msgs/msg/String, which cannot serve as a reference"),
    ("absent", r"no topic '/pose' \(trajectory\.topic\); the bag has: /odom \(nav_msgs/msg/Odom"),
]


@pytest.mark.parametrize(("kind", "needle"), BAD, ids=[c[0] for c in BAD])
def test_bad_bags_are_one_line_errors(tmp_path, kind, needle):
    path, topic = _bad(tmp_path, kind)
    with pytest.raises(ConfigError, match=needle) as err:
        reference_table(path, topic)
    assert "\n" not in str(err.value)


TRUNCATED = [("mcap", k) for k in (8, 100, 0.5, -30, -1)] + [
    # SQLite reads a file short of its unused last page; a cut into the pages is refused
    ("sqlite3", k)
    for k in (8, 100, 0.5, -5000)
]


@pytest.mark.parametrize(("storage", "keep"), TRUNCATED)
def test_a_truncated_bag_is_a_one_line_error_never_a_traceback(tmp_path, storage, keep):
    path, _ = _odom_bag(tmp_path / "b", storage, n=30)
    f = B.the_file(path)
    data = f.read_bytes()
    cut = int(len(data) * keep) if isinstance(keep, float) else keep % len(data)
    for target in (path, f):  # the directory and the lone file
        f.write_bytes(data[:cut])
        with pytest.raises(ConfigError, match=r"cannot be read as a rosbag2 bag") as err:
            reference_table(target, "/odom")
        assert "\n" not in str(err.value)


def test_a_log_needs_its_pose_topic_and_four_poses_within_the_reference(tmp_path):
    def text(ts, ns):
        return ("std_msgs/msg/String", [B.string(ts, 0, "x")] * 5)

    def early(ts, ns):  # 4 reference poses within the time of the first 3 poses
        stamps = [ns[0], ns[0] + 1, ns[0] + 2, ns[2]]
        return ("geometry_msgs/msg/PoseStamped", [B.pose_stamped(ts, s, 0, 0, 0) for s in stamps])

    path, (*_r, _ns) = _odom_bag(tmp_path / "b", n=10, __odom_str=text, __early=early)
    ref = lambda t: np.zeros((t.size, 3))  # noqa: E731
    with pytest.raises(ConfigError, match=r"no topic '/pose' \(--pose-topic\)"):
        log_table(path, LogTopics(pose="/pose"), wheel_base=0.5, reference=ref)
    with pytest.raises(ConfigError, match=r"cannot serve as the log's reference \(--reference"):
        log_table(path, LogTopics(reference="/odom_str"), wheel_base=0.5)
    with pytest.raises(ConfigError, match=r"3 poses within the time of the reference /early"):
        log_table(path, LogTopics(reference="/early"), wheel_base=0.5)


def test_log_topics_refuse_an_unknown_role():
    from slipbench.errors import UsageError

    assert LogTopics.of({"pose": "/a", "cmd": None}) == LogTopics(pose="/a")
    with pytest.raises(UsageError, match="unknown log topic role"):
        LogTopics.of({"poses": "/a"})


# ---------------------------------------------------------------------- robot.wheel_radius


def test_wheel_radius_leaves_the_hash_and_the_dump_alone():
    base = load_config(PAPER_YAML)
    set_ = load_config(PAPER_YAML, {"robot.wheel_radius": 0.033})
    assert base.robot.wheel_radius is None
    assert "wheel_radius" not in base.model_dump()["robot"]
    assert config_sha256(set_) == config_sha256(base)
    assert set_.design_dict() == base.design_dict()
    assert base.plant_dict() == {}
    assert set_.plant_dict() == {"wheel_radius": 0.033}  # a simulated result may depend on it
    assert "wheel_radius: 0.033" in dump_yaml(set_)
    assert dump_yaml(base) == dump_yaml(load_config(PAPER_YAML))
    for bad in (0, -0.1, "big", math.inf):
        with pytest.raises(ConfigError, match=r"robot\.wheel_radius"):
            load_config(PAPER_YAML, {"robot.wheel_radius": bad})


def test_the_default_reference_of_a_log_is_the_config_s_over_the_log_s_steps(paper_config):
    from slipbench.closedloop.trajectories import reference_poses
    from slipbench.experiments.score import config_reference

    prep = prepare(paper_config)
    sc = prep.scenario
    t = np.append(sc.t, sc.t[-1] + sc.sample_time)
    t_ns = np.round(t * 1e9).astype(np.int64)  # a bag's stamps, back in seconds
    got = config_reference(paper_config, (t_ns - t_ns[0]) * 1e-9)
    assert_allclose(got, sc.ref_poses, rtol=0, atol=1e-12)
    steps = np.full(sc.steps, sc.sample_time)
    assert_array_equal(reference_poses(sc.ref_wheels, steps, 0.5), sc.ref_poses)


def test_a_jump_in_a_bag_log_is_named_by_its_message(tmp_path):
    from slipbench.experiments.score import timing_warnings

    n = 40
    stamps = [EPOCH + k * STEP + (50 * STEP if k >= 30 else 0) for k in range(n)]
    path, _ = _odom_bag(tmp_path / "b", n=n, stamps=stamps)
    table = log_table(path, LogTopics(), wheel_base=0.5, reference=lambda t: np.zeros((n, 3)))
    (warning,) = timing_warnings(table, 0.1)
    assert "its time jumps by 5.1 s at message 31 " in warning


# ---------------------------------------------------------- orientation quaternions (issue 36)


def _quaternion_bag(tmp_path, scale: float, first: int = 4, n: int = 40):
    """A bag of /odom (unit quaternions) and, with the quaternions of message ``first + 1`` on
    scaled by ``scale``: /bad (Odometry), /bad_pose (PoseStamped) and /plan (a Path)."""
    ts = B.typestore()
    x, y, th, v, w = _circle(n)
    ns = [EPOCH + k * STEP for k in range(n)]

    def scaled(msg, k):
        return B.scale_quaternion(msg, scale) if k >= first else msg

    odom = [B.odometry(ts, ns[k], x[k], y[k], th[k], v[k], w[k]) for k in range(n)]
    bad = [scaled(B.odometry(ts, ns[k], x[k], y[k], th[k], v[k], w[k]), k) for k in range(n)]
    bad_pose = [scaled(B.pose_stamped(ts, ns[k], x[k], y[k], th[k]), k) for k in range(n)]
    plan = B.path(ts, ns[0], ns, x, y, th)
    plan.poses = [scaled(p, k) for k, p in enumerate(plan.poses)]
    topics = {
        "/odom": ("nav_msgs/msg/Odometry", odom),
        "/bad": ("nav_msgs/msg/Odometry", bad),
        "/bad_pose": ("geometry_msgs/msg/PoseStamped", bad_pose),
        "/plan": ("nav_msgs/msg/Path", [plan]),
    }
    return B.write_bag(tmp_path / "q", topics)


FAR = [
    (2.0, r"of norm 2: not a unit quaternion \(normalised only within \|norm - 1\| <= 0\.001\)"),
    (1e-3, r"of norm 0\.001: not a unit quaternion"),
    (1.002, r"of norm 1\.002: not a unit quaternion"),
    (0.0, r"zero orientation quaternion \(x, y, z, w\) = \(0, 0, 0, 0\): no orientation"),
    (math.nan, r"non-finite orientation quaternion \(x, y, z, w\) = \(nan, nan, nan, nan\)"),
    (math.inf, r"non-finite orientation quaternion"),
]


@pytest.mark.bad_input
@pytest.mark.parametrize(("scale", "needle"), FAR, ids=[str(c[0]) for c in FAR])
def test_a_zero_non_finite_or_far_from_unit_quaternion_is_refused_naming_its_message(
    tmp_path, scale, needle
):
    path = _quaternion_bag(tmp_path, scale)
    ref = lambda t: np.zeros((t.size, 3))  # noqa: E731
    cases = [
        ("/bad: message 5", lambda: reference_table(path, "/bad")),
        ("/bad_pose: message 5", lambda: reference_table(path, "/bad_pose")),
        ("/plan: pose 5", lambda: reference_table(path, "/plan")),
        ("/bad: message 5", lambda: log_table(path, LogTopics(pose="/bad"), wheel_base=0.5,
                                              reference=ref)),
        ("/bad_pose: message 5", lambda: log_table(path, LogTopics(reference="/bad_pose"),
                                                   wheel_base=0.5)),
        ("/plan: pose 5", lambda: log_table(path, LogTopics(reference="/plan"), wheel_base=0.5)),
    ]  # fmt: skip
    for where, read in cases:
        with pytest.raises(ConfigError, match=needle) as err:
            read()
        assert f"topic {where}: " in str(err.value)
        assert "\n" not in str(err.value)


@pytest.mark.bad_input
def test_a_quaternion_near_unit_norm_is_normalised_with_one_note(tmp_path):
    unit = _quaternion_bag(tmp_path / "unit", 1.0)
    near = _quaternion_bag(tmp_path / "near", 1 + 5e-4, first=0)
    rounded = _quaternion_bag(tmp_path / "rounded", 1 + 5e-7, first=0)  # float32-like: silent
    for topic in ("/bad", "/bad_pose", "/plan"):
        want = open_bag(unit).series(topic).values["theta"]
        assert_allclose(open_bag(near).series(topic).values["theta"], want, rtol=0, atol=1e-12)
        (note,) = bagread.reference_notes(near, topic)
        unit_name = "pose" if topic == "/plan" else "message"
        assert note == (
            f"{near}: topic {topic}: 40 of 40 orientation quaternions are not of unit norm (at "
            f"most |norm - 1| = 0.0005, at {unit_name} 1): normalised, as tf2 does "
            "(tolerance 0.001)"
        )
        assert bagread.reference_notes(rounded, topic) == ()
        assert bagread.reference_notes(unit, topic) == ()
    ref = lambda t: np.zeros((t.size, 3))  # noqa: E731
    a = log_table(unit, LogTopics(pose="/bad", reference="/plan"), wheel_base=0.5)
    b = log_table(near, LogTopics(pose="/bad", reference="/plan"), wheel_base=0.5)
    for c in ("theta", "theta_ref"):
        assert_allclose(b.columns[c], a.columns[c], rtol=0, atol=1e-12)
    assert [n.split(": ")[1] for n in b.notes] == ["topic /bad", "topic /plan"]
    assert a.notes == ()
    assert log_table(unit, LogTopics(pose="/bad"), wheel_base=0.5, reference=ref).notes == ()


# ------------------------------------------------------------------- bounded memory (issue 36)


@pytest.mark.bad_input
def test_a_long_path_is_refused_from_its_length_before_any_pose_is_decoded(tmp_path, monkeypatch):
    from rosbags.highlevel import AnyReader

    ts = B.typestore()
    n = 50
    x, y, th, *_ = _circle(n)
    ns = [EPOCH + k * STEP for k in range(n)]
    path = B.write_bag(
        tmp_path / "p", {"/plan": ("nav_msgs/msg/Path", [B.path(ts, EPOCH, ns, x, y, th)])}
    )
    decode = AnyReader.deserialize

    def no_path(self, raw, msgtype):
        assert msgtype != "nav_msgs/msg/Path", "a Path decoded as message objects"
        return decode(self, raw, msgtype)

    monkeypatch.setattr(AnyReader, "deserialize", no_path)
    monkeypatch.setenv("SLIPBENCH_MAX_CSV_ROWS", "20")  # the bound of 10^6, made small
    with pytest.raises(ConfigError) as err:
        reference_table(path, "/plan")
    assert str(err.value) == (
        f"{path}: topic /plan: a Path of 50 poses, more than 20 (the bound of a recorded input; "
        "cut the path, or raise SLIPBENCH_MAX_CSV_ROWS)"
    )
    monkeypatch.setenv("SLIPBENCH_MAX_CSV_ROWS", "50")
    assert_array_equal(reference_table(path, "/plan").columns["x"], x)  # from its bytes


FRAMES = {
    "every-length": lambda k: "f" * k,  # every alignment of the doubles: pose by pose
    "one-length": lambda k: "map",  # every pose of one size: read at once
    "the-first-differs": lambda k: "odom_frame" if k == 0 else "m",
    "the-last-differs": lambda k: "odom_frame" if k == 8 else "m",
}


@pytest.mark.parametrize("frames", FRAMES)
@pytest.mark.parametrize("little_endian", [True, False])
def test_a_path_read_from_its_bytes_equals_rosbags_decoding(little_endian, frames):
    ts = B.typestore("jazzy")
    rng = np.random.default_rng(3)
    n = 9
    poses = []
    for k in range(n):
        p = B.pose_stamped(ts, EPOCH + k * STEP + k, *rng.standard_normal(3))
        p.header.frame_id = FRAMES[frames](k)
        p.pose.position.z = 7.0
        poses.append(p)
    msg = ts.types["nav_msgs/msg/Path"](header=B._header(ts, EPOCH, "map_frame"), poses=poses)
    raw = bytes(ts.serialize_cdr(msg, "nav_msgs/msg/Path", little_endian=little_endian))
    stamps, data = bagread._path_poses(raw, "mem", 100)
    assert stamps.tolist() == [EPOCH + k * STEP + k for k in range(n)]
    want = [
        [p.pose.position.x, p.pose.position.y, *(getattr(p.pose.orientation, c) for c in "xyzw")]
        for p in poses
    ]
    assert_array_equal(data, want)
    assert bagread.path_length(raw, "mem") == n
    for cut in (3, 10, len(raw) // 2, len(raw) - 1):
        with pytest.raises(
            ConfigError, match=r"mem: cannot be read as a rosbag2 bag .* ends early"
        ):
            bagread._path_poses(raw[:cut], "mem", 100)


@pytest.mark.bad_input
def test_a_path_the_smoothing_spline_cannot_take_is_one_line(tmp_path, monkeypatch):
    import scipy.interpolate

    path, _ = _odom_bag(tmp_path / "b", n=30)
    table = reference_table(path, "/odom")

    def gcv_fails(*args, **kwargs):
        raise ValueError("Unable to find minimum of the GCV function: NaN result encountered.")

    monkeypatch.setattr(scipy.interpolate, "make_smoothing_spline", gcv_fails)
    with pytest.raises(ConfigError) as err:
        reference_from_table(table, np.arange(10) * 0.1, 0.5)
    assert str(err.value) == (
        f"{path}: topic /odom: the path t,x,y cannot be smoothed into a reference: Unable to "
        "find minimum of the GCV function: NaN result encountered."
    )
