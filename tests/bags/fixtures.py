"""Small ROS 2 bags for the tests, written with rosbags' own writer (no ROS installation).

``write_bag(path, topics, storage=, store=)`` writes ``topics`` (topic -> (type, messages),
each message a ``(stamp_ns, fields)`` pair built by the helpers below) as a rosbag2 directory
with the ``mcap`` or ``sqlite3`` storage and the ROS 2 Humble or Jazzy type definitions; the
receive time of each message is its stamp unless ``received`` says otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

STORES = {"humble": Stores.ROS2_HUMBLE, "jazzy": Stores.ROS2_JAZZY}
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


def typestore(store: str = "humble"):
    return get_typestore(STORES[store])


def _time(ts, ns: int):
    return ts.types["builtin_interfaces/msg/Time"](sec=int(ns // 10**9), nanosec=int(ns % 10**9))


def _header(ts, ns: int, frame: str = "odom"):
    return ts.types["std_msgs/msg/Header"](stamp=_time(ts, ns), frame_id=frame)


def _pose(ts, x: float, y: float, theta: float):
    g = ts.types
    q = g["geometry_msgs/msg/Quaternion"](
        x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2)
    )
    return g["geometry_msgs/msg/Pose"](
        position=g["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=q
    )


def _vector(ts, x: float, y: float, z: float = 0.0):
    return ts.types["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def _twist(ts, v: float, omega: float):
    return ts.types["geometry_msgs/msg/Twist"](
        linear=_vector(ts, v, 0.0), angular=_vector(ts, 0, 0, omega)
    )


def odometry(ts, ns, x, y, theta, v=0.0, omega=0.0):
    g = ts.types
    cov = np.zeros(36)
    return g["nav_msgs/msg/Odometry"](
        header=_header(ts, ns),
        child_frame_id="base_link",
        pose=g["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(ts, x, y, theta), covariance=cov),
        twist=g["geometry_msgs/msg/TwistWithCovariance"](
            twist=_twist(ts, v, omega), covariance=cov
        ),
    )


def pose_stamped(ts, ns, x, y, theta):
    return ts.types["geometry_msgs/msg/PoseStamped"](
        header=_header(ts, ns), pose=_pose(ts, x, y, theta)
    )


def pose_cov(ts, ns, x, y, theta):
    g = ts.types
    inner = g["geometry_msgs/msg/PoseWithCovariance"](
        pose=_pose(ts, x, y, theta), covariance=np.zeros(36)
    )
    return g["geometry_msgs/msg/PoseWithCovarianceStamped"](header=_header(ts, ns), pose=inner)


def path(ts, ns, stamps, xs, ys, thetas):
    poses = [
        pose_stamped(ts, s, x, y, th) for s, x, y, th in zip(stamps, xs, ys, thetas, strict=True)
    ]
    return ts.types["nav_msgs/msg/Path"](header=_header(ts, ns), poses=poses)


def joint_state(ts, ns, names, velocity):
    n = len(names)
    return ts.types["sensor_msgs/msg/JointState"](
        header=_header(ts, ns, ""),
        name=list(names),
        position=np.zeros(n),
        velocity=np.asarray(velocity, dtype=float),
        effort=np.zeros(0),
    )


def twist(ts, ns, v, omega):
    return _twist(ts, v, omega)


def twist_stamped(ts, ns, v, omega):
    return ts.types["geometry_msgs/msg/TwistStamped"](
        header=_header(ts, ns), twist=_twist(ts, v, omega)
    )


def vector3(ts, ns, x, y, z=0.0):
    return ts.types["geometry_msgs/msg/Vector3Stamped"](
        header=_header(ts, ns), vector=_vector(ts, x, y, z)
    )


def string(ts, ns, text):
    return ts.types["std_msgs/msg/String"](data=text)


def write_bag(
    out: Path,
    topics: Mapping[str, tuple[str, Sequence]],
    *,
    storage: str = "mcap",
    store: str = "humble",
    received: Mapping[str, Sequence[int]] | None = None,
) -> Path:
    """Write ``topics`` (topic -> (msgtype, [msg, ...])) as a bag at ``out``; each message's
    receive time is its header stamp (``received[topic]`` when given, and for a Twist)."""
    ts = typestore(store)
    out = Path(out)
    with Writer(out, version=9, storage_plugin=STORAGES[storage]) as w:
        conns = {t: w.add_connection(t, ty, typestore=ts) for t, (ty, _) in topics.items()}
        rows = []
        for t, (_ty, msgs) in topics.items():
            for k, msg in enumerate(msgs):
                header = getattr(msg, "header", None)
                ns = 0 if header is None else header.stamp.sec * 10**9 + header.stamp.nanosec
                if received and t in received:
                    ns = int(received[t][k])
                rows.append((ns, t, msg))
        rows.sort(key=lambda r: r[0])
        for ns, t, msg in rows:
            w.write(conns[t], ns, ts.serialize_cdr(msg, topics[t][0]))
    return out


def scale_quaternion(msg, scale: float):
    """``msg`` (an Odometry, PoseStamped or PoseWithCovarianceStamped) with its orientation
    quaternion multiplied by ``scale`` (a quaternion off unit norm, zero or non-finite)."""
    pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
    q = pose.orientation
    q.x, q.y, q.z, q.w = (scale * v for v in (q.x, q.y, q.z, q.w))
    return msg


def the_file(bag: Path) -> Path:
    """The storage file of a bag directory (its one .mcap or .db3)."""
    (f,) = [p for p in Path(bag).iterdir() if p.suffix in (".mcap", ".db3")]
    return f


def imu(ts, ns, yaw_rate):
    """A ``sensor_msgs/msg/Imu`` of yaw rate ``angular_velocity.z`` [rad/s] (no orientation:
    its covariance's first element -1, as REP 145 says)."""
    g = ts.types
    cov = np.zeros(9)
    unknown = np.zeros(9)
    unknown[0] = -1.0
    return g["sensor_msgs/msg/Imu"](
        header=_header(ts, ns, "imu_link"),
        orientation=g["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=unknown,
        angular_velocity=_vector(ts, 0.0, 0.0, yaw_rate),
        angular_velocity_covariance=cov,
        linear_acceleration=_vector(ts, 0.0, 0.0, 0.0),
        linear_acceleration_covariance=cov,
    )


def with_topics(source: Path, out: Path, topics: Mapping[str, tuple[str, Sequence]]) -> Path:
    """A copy of the bag ``source`` (its messages as they are) with ``topics`` added (as
    :func:`write_bag` takes them), in time order, as the mcap bag ``out``."""
    from rosbags.rosbag2 import Reader

    ts = typestore()
    rows = []
    with Reader(source) as r, Writer(out, version=9, storage_plugin=STORAGES["mcap"]) as w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=ts) for c in r.connections}
        for conn, ns, raw in r.messages():
            rows.append((ns, 0, conns[conn.id], bytes(raw)))
        for t, (ty, msgs) in topics.items():
            conn = w.add_connection(t, ty, typestore=ts)
            for msg in msgs:
                ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                rows.append((ns, 1, conn, bytes(ts.serialize_cdr(msg, ty))))
        rows.sort(key=lambda row: (row[0], row[1]))
        for ns, _, conn, raw in rows:
            w.write(conn, ns, raw)
    return out
