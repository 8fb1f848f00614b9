"""Recorded references and logs from ROS 2 bags (rosbag2, MCAP or SQLite storage).

A *bag* is a rosbag2 directory (``metadata.yaml`` with its ``.mcap`` or ``.db3`` files), a
single ``.mcap`` or ``.db3`` file (read without a ``metadata.yaml``), or a directory without
``metadata.yaml`` holding exactly one such file (several are refused, saying so); a missing
``run.mcap`` beside a directory ``run/`` holding ``run.mcap`` (what ``--bag run.mcap`` writes)
reads ``run/``.  Its files must be regular files (a FIFO or a device would block the reader: it is
refused before anything is opened).  It is read with ``rosbags`` (no ROS
installation): the message definitions the bag carries decode it, and a bag without them
(an SQLite bag of ROS 2 Humble) is decoded with the ROS 2 Humble definitions, which are the
Jazzy ones for every type read here.  Only CDR messages are read.

What each topic may carry (the role it serves):

- ``nav_msgs/msg/Odometry``: a pose (x, y, heading) and, for a log's ``wheel_tv``, its body
  twist (``twist.twist.linear.x`` = v, ``angular.z`` = omega -> v_r, v_l);
- ``geometry_msgs/msg/PoseStamped``, ``geometry_msgs/msg/PoseWithCovarianceStamped``: a pose;
- ``nav_msgs/msg/Path`` (the last message of the topic): a reference path, its poses timed by
  their stamps or by arc length / ``trajectory.speed``; read from its bytes into arrays (no
  message object per pose), its pose count checked against the bound first;
- ``sensor_msgs/msg/JointState``: wheel speeds, velocity [rad/s] x ``robot.wheel_radius`` [m]
  of the joints [right, left] (by name, default the first two);
- ``geometry_msgs/msg/Twist``, ``geometry_msgs/msg/TwistStamped``: commands (v, omega ->
  v_r, v_l by the inverse kinematics with ``robot.wheel_base``);
- raw sensor topics, the inputs of a slip estimator (:func:`log_table`'s ``estimate``): a
  ``sensor_msgs/msg/JointState``'s wheel speeds (velocity x ``robot.wheel_radius``), a
  ``sensor_msgs/msg/Imu``'s yaw rate (``angular_velocity.z`` [rad/s]) and a forward ground
  speed, ``twist(.twist).linear.x`` [m/s] of a ``nav_msgs/msg/Odometry`` or a
  ``geometry_msgs/msg/TwistStamped`` (odometry or GNSS);
- ``geometry_msgs/msg/Vector3Stamped``: commands (x = v_r, y = v_l [m/s], slipbench's own),
  true slips and slip estimates (x right, y left), a physical plant's sideways skid speed
  (x [m/s], ``sim --bag``'s ``lateral_skid``).

The heading is ``atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))`` of the orientation quaternion
normalised, unwrapped along the topic (continuous, as the simulator's).  Quaternions are
normalised as tf2 does: one whose norm is within :data:`QUATERNION_TOLERANCE` (1e-3) of 1
(``|norm - 1| <= 1e-3``) is divided by its norm, with a note (a warning line) naming the topic
when some are off by more than :data:`QUATERNION_ROUNDING` (1e-6, float32 rounding: silent);
a zero, non-finite or farther one is refused, naming the topic and its first such message (or
pose of a Path).  This holds for a log's pose and reference topics and for a bag reference.

Frames are not read: a log's poses and its reference must be in one frame; a reference is
integrated from the origin with heading 0 as every reference is
(:mod:`slipbench.closedloop.recorded`).  ``/tf``, covariances and the z, roll and pitch of a
pose are not read.

Time is the message's ``header.stamp``; when every stamp of a topic is zero (or the type has
no header: ``Twist``) the bag's receive time, which a note says.  Times are kept as integer
nanoseconds until they are made relative to the first sample, so a bag of epoch stamps loses
no precision.  A topic's times must strictly increase; a pose must be finite; a topic needs
:data:`~slipbench.closedloop.recorded.MIN_ROWS` samples and at most
:func:`~slipbench.closedloop.recorded.max_rows` (``SLIPBENCH_MAX_CSV_ROWS``).

A bag is opened once per command (keyed by its path, sizes and modification times) and each
topic decoded once.  Every problem -- a missing, empty, truncated or corrupt bag, a topic that
is not there (the error lists the topics that are, with their types), a type that cannot serve,
too few samples, times that do not increase, a non-finite pose, a joint name not in the
message -- is a one-line :class:`~slipbench.errors.ConfigError`.

The readers return :class:`~slipbench.closedloop.recorded.Table` objects, so a bag reference
goes through :func:`~slipbench.closedloop.recorded.reference_from_table` (the smoothing and
derivatives of a ``t,x,y`` CSV) and a bag log through the score of a ``trace.csv``.
"""

from __future__ import annotations

import os
import stat
import struct
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from slipbench.bags.layout import (
    CDR_HEADER,
    IMU,
    JOINT_STATE,
    METADATA_FILE,
    ODOMETRY,
    PATH,
    POSE_COV,
    POSE_DOUBLES,
    POSE_STAMPED,
    STAMP,
    SUFFIXES,
    TWIST,
    TWIST_STAMPED,
    VECTOR3_STAMPED,
    stamp_ns,
    typestore,
)
from slipbench.closedloop.recorded import MAX_COORDINATE, MIN_ROWS, Table, max_rows
from slipbench.design.model import wheels_from_v_omega
from slipbench.errors import ConfigError, SlipbenchError, UsageError

if TYPE_CHECKING:
    from slipbench.closedloop.estimators.replay import SensorSamples

__all__ = [
    "CMD_TYPES",
    "LOG_ROLES",
    "POSE_TYPES",
    "SENSOR_ROLES",
    "Bag",
    "LogTopics",
    "is_bag",
    "log_table",
    "open_bag",
    "reference_notes",
    "reference_span",
    "reference_table",
]

#: Types read as a pose.
POSE_TYPES = (ODOMETRY, POSE_STAMPED, POSE_COV)
#: Types read as commands (``--cmd-topic``).
CMD_TYPES = (TWIST, TWIST_STAMPED, JOINT_STATE, VECTOR3_STAMPED)
#: Types a recorded reference may have (``trajectory.kind: rosbag``).
REFERENCE_TYPES = (*POSE_TYPES, PATH, JOINT_STATE)
#: The roles of a log's topics -> the types each accepts.
LOG_ROLES = {
    "pose": POSE_TYPES,
    "reference": (*POSE_TYPES, PATH),
    "cmd": CMD_TYPES,
    "slip": (VECTOR3_STAMPED,),
    "slip_estimate": (VECTOR3_STAMPED,),
    "lateral_skid": (VECTOR3_STAMPED,),
}
#: The roles of a log's raw sensor topics (what a slip estimator reads) -> the types each
#: accepts; they are roles of :data:`LOG_ROLES` too.
SENSOR_ROLES = {
    "joint_state": (JOINT_STATE,),
    "imu": (IMU,),
    "speed": (ODOMETRY, TWIST_STAMPED),
}
LOG_ROLES.update(SENSOR_ROLES)
_SHOWN_TOPICS = 12
#: An orientation quaternion whose norm is within this of 1 is normalised (with a note, as tf2
#: normalises and warns); a zero, non-finite or farther one is refused.
QUATERNION_TOLERANCE = 1e-3
#: Quaternions off unit norm by at most this (the rounding of a float32 recorder) are normalised
#: without a note.
QUATERNION_ROUNDING = 1e-6


def _clip(text: str, limit: int = 120) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


#: The longest topic name an error line shows whole (longer ones are quoted and cut).
TOPIC_SHOWN = 80


def _topic(name: str) -> str:
    """A topic name for an error line: as it is when short and printable, else quoted and cut
    (:func:`slipbench.io.quote`, as other user text is)."""
    from slipbench.io import quote

    return name if len(name) <= TOPIC_SHOWN and name.isprintable() else quote(name, TOPIC_SHOWN)


def _types(types: Iterable[str]) -> str:
    names = list(types)
    return ", ".join(names[:-1]) + f" or {names[-1]}" if len(names) > 1 else names[0]


# ------------------------------------------------------------------------------ the bag file


_EXPECTED = "a rosbag2 bag (a directory with metadata.yaml, or a .mcap or .db3 file)"


def _stat(path: Path, *, follow: bool = True) -> os.stat_result | None:
    """``path``'s status (None: it does not exist); any other failure to look at it (no
    permission) is a one-line error."""
    try:
        return path.stat() if follow else path.lstat()
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as exc:
        msg = f"{path}: cannot read: {exc.strerror or exc}"
        raise ConfigError(msg) from None


def _entries(directory: Path) -> list[Path]:
    try:
        return sorted(directory.iterdir())
    except OSError as exc:
        msg = f"{directory}: cannot read: {exc.strerror or exc}"
        raise ConfigError(msg) from None


def _storage_files(directory: Path) -> list[Path]:
    """The ``.mcap``/``.db3`` entries of a directory (whatever they are: a FIFO is refused by
    the reader, never opened)."""
    return [p for p in _entries(directory) if p.suffix in SUFFIXES]


def _has_metadata(directory: Path) -> bool:
    return _stat(directory / METADATA_FILE, follow=False) is not None


def _written_as_directory(path: Path) -> Path | None:
    """For a missing ``run.mcap``: the rosbag2 directory ``run/`` holding ``run.mcap`` (what
    ``sim --bag run.mcap`` writes), if it is there."""
    if path.suffix not in SUFFIXES:
        return None
    directory = path.with_suffix("")
    st = _stat(directory)
    if st is None or not stat.S_ISDIR(st.st_mode) or _stat(directory / path.name) is None:
        return None
    return directory


def is_bag(path: Path | str) -> bool:
    """Whether ``path`` is read as a bag: a path ending ``.mcap``/``.db3`` (whether it exists or
    not: a missing bag is an error of the bag reader, not of the CSV one), or a directory with
    ``metadata.yaml`` or with ``.mcap``/``.db3`` files (one is a bag; several are refused by the
    reader, which says why)."""
    path = Path(path)
    if path.suffix in SUFFIXES:
        return True
    try:
        return path.is_dir() and (_has_metadata(path) or bool(_storage_files(path)))
    except (OSError, ConfigError):  # cannot look inside: the bag reader says so in one line
        return True


def _resolve(path: Path) -> tuple[Path, str]:
    """What rosbags opens for ``path`` (see :func:`is_bag`) and the name an error shows; one-line
    errors otherwise.  Every file rosbags would open is a regular file (a FIFO or a device in a
    bag would block the reader, and an SQLite FIFO even SIGTERM)."""
    from slipbench.io import require_file

    shown = str(path)
    st = _stat(path)
    if st is None:
        written = _written_as_directory(path)
        if written is None:
            msg = f"{path}: no such bag (expected {_EXPECTED})"
            raise ConfigError(msg)
        path, shown, st = written, str(written), _stat(written)
    if stat.S_ISDIR(st.st_mode):
        if _has_metadata(path):
            require_file(
                path / METADATA_FILE, ConfigError, missing="no such file", kind="a YAML file"
            )
            for entry in _entries(path):  # what the metadata may name: regular files only
                mode = _stat(entry)
                if mode is not None and not stat.S_ISDIR(mode.st_mode):
                    require_file(entry, ConfigError, missing="no such file", kind="a file of a bag")
            return path, shown
        found = _storage_files(path)
        if len(found) != 1:
            names = ", ".join(p.name for p in found[:4]) + (", ..." if len(found) > 4 else "")
            holds = f"{len(found)} .mcap/.db3 files ({_clip(names, 100)})" if found else "none"
            msg = (
                f"{path}: not a bag: a directory without metadata.yaml is read as a bag only "
                f"when it holds one .mcap/.db3 file, this one holds {holds}"
                f"{'; name one of them' if found else ''}"
            )
            raise ConfigError(msg)
        path = found[0]
    require_file(path, ConfigError, missing="no such bag", kind=_EXPECTED)
    if path.stat().st_size == 0:
        msg = f"{path}: empty file, expected {_EXPECTED}"
        raise ConfigError(msg)
    return path, shown


def _fingerprint(path: Path) -> tuple:
    """Names, sizes and modification times of what a bag's reader opens."""
    files = _entries(path) if path.is_dir() else [path]
    out = []
    for p in files:
        try:
            st = p.stat()
        except OSError:
            continue
        out.append((p.name, st.st_size, st.st_mtime_ns))
    return tuple(out)


class _Reading:
    """Context: any exception of rosbags (or of a corrupt file) becomes a one-line error."""

    def __init__(self, source: str):
        self.source = source

    def __enter__(self) -> _Reading:
        return self

    def __exit__(self, kind, exc, tb) -> bool:
        passes = (SlipbenchError, MemoryError)  # a MemoryError is no corrupt file
        if exc is None or isinstance(exc, passes) or not isinstance(exc, Exception):
            return False
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        msg = (
            f"{self.source}: cannot be read as a rosbag2 bag (truncated or corrupt?): {_clip(text)}"
        )
        raise ConfigError(msg) from exc


@dataclass(frozen=True, eq=False)
class Series:
    """One topic's samples: their times (integer ns), message numbers and decoded fields.

    ``values``: for a pose ``x, y, theta`` (and ``v, omega`` of an Odometry); for a
    Vector3Stamped ``x, y, z``; for a Twist ``v, omega``; for a JointState ``names`` and
    ``velocity`` (one tuple and one array per message).  ``index`` numbers the samples in
    messages (1-based) or, for a Path, in poses.  ``stamped``: False when the times are the
    receive times (all header stamps zero, or no header).
    """

    source: str
    topic: str
    msgtype: str
    t_ns: NDArray
    index: NDArray
    values: dict[str, Any]
    unit: str = "message"
    stamped: bool = True
    count: int = 1  # messages on the topic (a Path: how many Path messages)

    @property
    def rows(self) -> int:
        return int(self.t_ns.size)

    def where(self, k: int) -> str:
        """``<source>: <unit> <n>`` of sample ``k``, for an error line."""
        return f"{self.source}: {self.unit} {int(self.index[k])}"


def _stamp_ns(header) -> int:
    return stamp_ns(int(header.stamp.sec), int(header.stamp.nanosec))


def _pose_row(pose) -> tuple[float, ...]:
    """``x, y`` and the orientation quaternion ``qx, qy, qz, qw`` of a ``geometry_msgs/Pose``
    (the heading is computed per topic, :func:`_orientation`)."""
    q = pose.orientation
    p = pose.position
    return float(p.x), float(p.y), float(q.x), float(q.y), float(q.z), float(q.w)


def _decode(msgtype: str, msg) -> tuple[int | None, tuple]:
    """The header stamp (None: no header) and the fields of one message."""
    if msgtype == ODOMETRY:
        tw = msg.twist.twist
        row = (*_pose_row(msg.pose.pose), float(tw.linear.x), float(tw.angular.z))
        return _stamp_ns(msg.header), row
    if msgtype == POSE_STAMPED:
        return _stamp_ns(msg.header), _pose_row(msg.pose)
    if msgtype == POSE_COV:
        return _stamp_ns(msg.header), _pose_row(msg.pose.pose)
    if msgtype == TWIST:
        return None, (float(msg.linear.x), float(msg.angular.z))
    if msgtype == TWIST_STAMPED:
        return _stamp_ns(msg.header), (float(msg.twist.linear.x), float(msg.twist.angular.z))
    if msgtype == VECTOR3_STAMPED:
        v = msg.vector
        return _stamp_ns(msg.header), (float(v.x), float(v.y), float(v.z))
    if msgtype == IMU:
        return _stamp_ns(msg.header), (float(msg.angular_velocity.z),)
    if msgtype == JOINT_STATE:
        velocity = np.asarray(msg.velocity, dtype=float).copy()
        return _stamp_ns(msg.header), (tuple(str(n) for n in msg.name), velocity)
    msg_ = f"no decoder for {msgtype}"  # pragma: no cover - the roles check the type first
    raise ConfigError(msg_)


_POSE = ("x", "y", "qx", "qy", "qz", "qw")
_FIELDS = {
    ODOMETRY: (*_POSE, "v", "omega"),
    POSE_STAMPED: _POSE,
    POSE_COV: _POSE,
    TWIST: ("v", "omega"),
    TWIST_STAMPED: ("v", "omega"),
    VECTOR3_STAMPED: ("x", "y", "z"),
    IMU: ("omega",),
}
_DECODED = (*_FIELDS, PATH, JOINT_STATE)


def _series(source, topic, msgtype, received, stamps, rows) -> Series:
    """A topic's :class:`Series` from its messages (receive times, stamps, decoded rows)."""
    n = len(rows)
    index = np.arange(1, n + 1)
    stamped = any(s for s in stamps if s is not None)
    if not stamped:
        _check_received(source, received)
    t_ns = np.asarray(stamps if stamped else received, dtype=np.int64)
    if msgtype == JOINT_STATE:
        values: dict[str, Any] = {"names": [r[0] for r in rows], "velocity": [r[1] for r in rows]}
    else:
        data = np.asarray(rows, dtype=float).reshape(n, len(_FIELDS[msgtype]))
        values = {name: data[:, i].copy() for i, name in enumerate(_FIELDS[msgtype])}
        if "qw" in values:
            values.update(_orientation(values))
    return Series(source, topic, msgtype, t_ns, index, values, stamped=stamped, count=n)


_INT64_MAX = 2**63 - 1


def _check_received(source: str, received: list[int]) -> None:
    """Receive times (a bag's uint64 ns) are kept as int64: refuse the first one beyond."""
    if received and max(received) > _INT64_MAX:
        k = next(i for i, ns in enumerate(received) if ns > _INT64_MAX)
        msg = (
            f"{source}: message {k + 1}: receive time {received[k]} ns is beyond 2^63 - 1 ns "
            "(the year 2262), and the topic's header stamps, which would be used instead, are "
            "all zero: a corrupt bag?"
        )
        raise ConfigError(msg)


def _orientation(values: dict[str, NDArray]) -> dict[str, NDArray]:
    """The heading ``theta`` (unwrapped) of the quaternions ``qx, qy, qz, qw`` normalised, their
    norms ``qnorm`` and the quaternions ``q`` (n, 4), without a floating-point warning (a zero,
    huge or non-finite quaternion gives a NaN heading and is refused by :func:`_check_pose`)."""
    q = np.stack([values.pop(k) for k in ("qx", "qy", "qz", "qw")], axis=-1)
    with np.errstate(all="ignore"):
        scale = np.max(np.abs(q), axis=-1)  # scaled: the norm of a huge quaternion is no inf
        unit = q / scale[:, None]
        norm = np.where(scale > 0, scale * np.sqrt(np.sum(unit * unit, axis=-1)), scale)
        x, y, z, w = (q / norm[:, None]).T
        theta = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    theta[~(np.isfinite(norm) & (norm > 0))] = np.nan
    return {"theta": _unwrap(theta), "qnorm": norm, "q": q}


def _unwrap(theta: NDArray) -> NDArray:
    """``np.unwrap`` that leaves non-finite values in place (they are refused later, by
    message number)."""
    ok = np.isfinite(theta)
    if ok.all():
        return np.unwrap(theta)
    out = theta.copy()
    out[ok] = np.unwrap(theta[ok])
    return out


#: The bytes of a CDR stamp and of a pose's doubles.
_STAMP_SIZE = struct.calcsize("<" + STAMP)
_POSE_SIZE = 8 * POSE_DOUBLES


class _Cdr:
    """A cursor over one CDR-serialized message (``raw``: the 4-byte encapsulation header,
    then the data, aligned from its start); a read past the end is a one-line error."""

    def __init__(self, raw: bytes, source: str):
        self.raw, self.source = raw, source
        if len(raw) < CDR_HEADER or raw[1] not in (0, 1):
            self._short()
        self.order = "<" if raw[1] == 1 else ">"
        self.at = CDR_HEADER

    def _short(self):
        msg = f"{self.source}: cannot be read as a rosbag2 bag (truncated or corrupt?): a Path "
        msg += f"message of {len(self.raw)} bytes ends early"
        raise ConfigError(msg)

    def align(self, size: int) -> None:
        self.at += -(self.at - CDR_HEADER) % size

    def take(self, fmt: str, size: int, align: int) -> tuple:
        self.align(align)
        if self.at + size > len(self.raw):
            self._short()
        out = struct.unpack_from(self.order + fmt, self.raw, self.at)
        self.at += size
        return out

    def skip_string(self) -> None:
        (length,) = self.take("I", 4, 4)
        if self.at + length > len(self.raw):
            self._short()
        self.at += length


def path_length(raw: bytes, source: str) -> int:
    """The number of poses of a serialized ``nav_msgs/msg/Path``, read from its bytes (the
    header and the sequence length) without decoding it."""
    c = _Cdr(raw, source)
    c.take(STAMP, _STAMP_SIZE, 4)  # header.stamp
    c.skip_string()  # header.frame_id
    return int(c.take("I", 4, 4)[0])


def _path_poses(raw: bytes, source: str, limit: int) -> tuple[NDArray, NDArray]:
    """The pose stamps (n,) [ns] and ``x, y, qx, qy, qz, qw`` (n, 6) of a serialized
    ``nav_msgs/msg/Path``, parsed into arrays (no message object per pose: a Path of 10^6 poses
    takes 56 MB, not the gigabytes of decoded messages); more than ``limit`` poses are refused
    from the sequence length, before any pose is read."""
    n = path_length(raw, source)
    if n > limit:
        msg = (
            f"{source}: a Path of {n} poses, more than {limit} (the bound of a recorded input; "
            "cut the path, or raise SLIPBENCH_MAX_CSV_ROWS)"
        )
        raise ConfigError(msg)
    c = _Cdr(raw, source)
    c.take(STAMP, _STAMP_SIZE, 4)
    c.skip_string()
    c.take("I", 4, 4)
    # each pose: header (stamp, frame_id), then the doubles (position, orientation) aligned to 8
    if n * (_STAMP_SIZE + 4 + _POSE_SIZE) > len(raw):  # the smallest pose: 68 bytes
        c._short()
    stamps = np.empty(n, dtype=np.int64)
    data = np.empty((n, POSE_DOUBLES))
    for k in range(n):
        if k == 1 and _regular_poses(c, stamps[1:], data[1:]):
            break
        sec, nsec = c.take(STAMP, _STAMP_SIZE, 4)
        stamps[k] = stamp_ns(sec, nsec)
        c.skip_string()
        data[k] = c.take(f"{POSE_DOUBLES}d", _POSE_SIZE, 8)
    return stamps, data[:, [0, 1, 3, 4, 5, 6]]  # z left out


def _regular_poses(c: _Cdr, stamps: NDArray, data: NDArray) -> bool:
    """Read the poses from ``c``'s position (the second pose, 8-aligned after the first one's
    doubles) at once when they all have the frame_id length of the first of them (then every
    pose has the same size); False (nothing read) when they do not."""
    raw, at, m = c.raw, c.at, stamps.size
    head = _STAMP_SIZE + 4  # the stamp, then the length of the frame_id
    if (at - CDR_HEADER) % 8 or at + head > len(raw):
        return False
    (length,) = struct.unpack_from(c.order + "I", raw, at + _STAMP_SIZE)
    doubles = head + length + (-(head + length)) % 8
    size = doubles + _POSE_SIZE
    if at + m * size > len(raw):
        return False
    o = c.order
    layout = np.dtype(
        {
            "names": ["sec", "nsec", "length", "values"],
            "formats": [o + "i4", o + "u4", o + "u4", (o + "f8", (POSE_DOUBLES,))],
            "offsets": [0, 4, _STAMP_SIZE, doubles],
            "itemsize": size,
        }
    )
    poses = np.frombuffer(raw, layout, count=m, offset=at)
    if not (poses["length"] == length).all():
        return False
    stamps[:] = stamp_ns(poses["sec"].astype(np.int64), poses["nsec"])
    data[:] = poses["values"]
    c.at = at + m * size
    return True


def _path_series(source, topic, raw: bytes, count: int, limit: int) -> Series:
    """The poses of a topic's last ``nav_msgs/msg/Path`` message (``raw``, its CDR bytes), by
    their stamps; ``count``: the topic's Path messages."""
    stamps, data = _path_poses(raw, source, limit)
    n = stamps.size
    values = {name: data[:, i].copy() for i, name in enumerate(_POSE)}
    values.update(_orientation(values))
    stamped = bool(stamps.any())
    t_ns = stamps if stamped else np.zeros(n, dtype=np.int64)
    index = np.arange(1, n + 1)
    return Series(source, topic, PATH, t_ns, index, values, "pose", stamped, count)


@dataclass(frozen=True, eq=False)
class Bag:
    """An opened bag: its topics (name -> (type, message count)) and the topics decoded so
    far (each decoded once, several in one pass by :meth:`load`)."""

    path: Path
    source: str
    topics: dict[str, tuple[str, int]]
    _decoded: dict[str, Series] = field(default_factory=dict, repr=False)

    def listing(self) -> str:
        """The topics and their types, as an error line shows them."""
        items = [f"{_topic(t)} ({ty}, {n} messages)" for t, (ty, n) in sorted(self.topics.items())]
        more = len(items) - _SHOWN_TOPICS
        shown = ", ".join(items[:_SHOWN_TOPICS]) + (f", ... ({more} more)" if more > 0 else "")
        return shown

    def require(self, topic: str, types: tuple[str, ...], role: str, key: str = "") -> str:
        """The type of ``topic``, which must be in the bag and of one of ``types`` (the
        ``role`` and the option or config ``key`` name it in the error)."""
        from slipbench.io import quote

        what = f" ({key})" if key else ""
        if topic not in self.topics:
            msg = f"{self.source}: no topic {quote(topic, TOPIC_SHOWN)}{what}; the bag has: "
            msg += self.listing()
            raise ConfigError(msg)
        msgtype, _ = self.topics[topic]
        if msgtype not in types:
            msg = (
                f"{self.source}: topic {_topic(topic)} is {msgtype}, which cannot serve as {role}"
                f"{what}: expected {_types(types)}"
            )
            raise ConfigError(msg)
        return msgtype

    def load(self, topics: Iterable[str]) -> None:
        """Decode the ``topics`` not decoded yet, in one pass over the bag."""
        wanted = [t for t in dict.fromkeys(topics) if t not in self._decoded]
        if not wanted:
            return
        limit = max_rows()
        for t in wanted:
            msgtype, count = self.topics[t]
            if msgtype not in _DECODED:  # pragma: no cover - require() came first
                msg = f"{self.source}: topic {_topic(t)}: {msgtype} is not read"
                raise ConfigError(msg)
            if count > limit:
                msg = (
                    f"{self.source}: topic {_topic(t)}: {count} messages, more than {limit} "
                    "(the bound of a recorded input; cut the bag, or raise SLIPBENCH_MAX_CSV_ROWS)"
                )
                raise ConfigError(msg)
        from rosbags.highlevel import AnyReader

        received: dict[str, list[int]] = {t: [] for t in wanted}
        stamps: dict[str, list] = {t: [] for t in wanted}
        rows: dict[str, list] = {t: [] for t in wanted}
        with _Reading(self.source), AnyReader([self.path], default_typestore=typestore()) as r:
            conns = [c for c in r.connections if c.topic in received]
            for conn, ns, raw in r.messages(connections=conns):
                topic = conn.topic
                if len(received[topic]) >= limit:
                    msg = f"{self.source}: topic {_topic(topic)}: more than {limit} messages"
                    raise ConfigError(msg)
                received[topic].append(int(ns))
                if conn.msgtype == PATH:  # only the last one is read: its bytes, kept
                    rows[topic] = [bytes(raw)]
                    continue
                stamp, row = _decode(conn.msgtype, r.deserialize(raw, conn.msgtype))
                stamps[topic].append(stamp)
                rows[topic].append(row)
        for t in wanted:
            source = f"{self.source}: topic {_topic(t)}"
            msgtype = self.topics[t][0]
            if msgtype == PATH:
                if not rows[t]:
                    msg = f"{source}: no Path message"
                    raise ConfigError(msg)
                series = _path_series(source, t, rows[t][0], len(received[t]), limit)
            else:
                series = _series(source, t, msgtype, received[t], stamps[t], rows[t])
            self._decoded[t] = series

    def series(self, topic: str) -> Series:
        """The decoded ``topic`` (:meth:`require` it first)."""
        self.load([topic])
        return self._decoded[topic]


def open_bag(path: Path | str) -> Bag:
    """The bag at ``path`` with its topic list (one-line errors for a missing, empty,
    truncated or corrupt bag); opened once while its files are unchanged."""
    target, shown = _resolve(Path(path))
    return _open_cached(str(target), _fingerprint(target), shown)


@lru_cache(maxsize=8)
def _open_cached(target: str, fingerprint: tuple, shown: str) -> Bag:
    from rosbags.highlevel import AnyReader

    path = Path(target)
    with _Reading(shown), AnyReader([path], default_typestore=typestore()) as r:
        topics = {t: (info.msgtype or "?", int(info.msgcount)) for t, info in r.topics.items()}
        total = int(r.message_count)
        noncdr = {
            c.topic
            for c in r.connections
            if getattr(c.ext, "serialization_format", "cdr") != "cdr"  # pragma: no cover
        }
    if total == 0 or not topics:
        msg = f"{shown}: empty bag (no messages)"
        raise ConfigError(msg)
    for t in noncdr:  # pragma: no cover - rosbags refuses them when opening
        topics.pop(t, None)
    return Bag(path, shown, topics)


# --------------------------------------------------------------------------------- checks


def _check_count(s: Series, what: str = "samples") -> None:
    if s.rows < MIN_ROWS:
        msg = f"{s.source}: {s.rows} {what}, at least {MIN_ROWS} are required"
        raise ConfigError(msg)


def _check_times(s: Series, t_ns: NDArray | None = None, hint: str = "") -> None:
    t_ns = s.t_ns if t_ns is None else t_ns
    steps = np.diff(t_ns)
    bad = np.flatnonzero(~(steps > 0))
    if bad.size:
        k = int(bad[0]) + 1
        what = "duplicated" if steps[k - 1] == 0 else "decreasing"
        kind = "stamp" if s.stamped else "receive time"
        rel = (t_ns - t_ns[0]) * 1e-9
        msg = (
            f"{s.where(k)}: {kind} {rel[k]:.9g} s (from the first) is not after the previous "
            f"{rel[k - 1]:.9g} s ({what} time){hint}"
        )
        raise ConfigError(msg)


def _time_note(s: Series) -> tuple[str, ...]:
    if s.stamped or s.msgtype in (TWIST, PATH):
        return ()
    return (
        f"{s.source}: every header stamp is zero: the bag's receive times are used as the "
        "message times",
    )


def _check_pose(s: Series) -> None:
    """Refuse the first pose whose position is not finite or beyond
    :data:`~slipbench.closedloop.recorded.MAX_COORDINATE`, or whose orientation quaternion is
    zero, not finite or off unit norm by more than :data:`QUATERNION_TOLERANCE`."""
    x, y = s.values["x"], s.values["y"]
    xy = np.isfinite(x) & np.isfinite(y)
    near = (np.abs(x) <= MAX_COORDINATE) & (np.abs(y) <= MAX_COORDINATE)
    q, norm = s.values["q"], s.values["qnorm"]
    with np.errstate(invalid="ignore"):
        unit = np.abs(norm - 1.0) <= QUATERNION_TOLERANCE
    bad = np.flatnonzero(~(xy & near & np.isfinite(q).all(axis=1) & unit))
    if not bad.size:
        return
    k = int(bad[0])
    shown = ", ".join(f"{v:g}" for v in q[k])
    if not xy[k]:
        what = f"non-finite pose (x {x[k]:g}, y {y[k]:g})"
    elif not near[k]:
        what = (
            f"position (x {x[k]:g}, y {y[k]:g}) beyond +-{MAX_COORDINATE:g} m: not a pose in "
            "metres (a reference's smoothing spline and the tracking error would overflow)"
        )
    elif not np.isfinite(q[k]).all():
        what = f"non-finite orientation quaternion (x, y, z, w) = ({shown})"
    elif norm[k] == 0:
        what = "zero orientation quaternion (x, y, z, w) = (0, 0, 0, 0): no orientation"
    else:
        what = (
            f"orientation quaternion (x, y, z, w) = ({shown}) of norm {norm[k]:.6g}: not a "
            f"unit quaternion (normalised only within |norm - 1| <= {QUATERNION_TOLERANCE:g})"
        )
    msg = f"{s.where(k)}: {what}"
    raise ConfigError(msg)


def _quaternion_note(s: Series) -> tuple[str, ...]:
    """A note when quaternions of ``s`` were normalised (off unit norm by more than
    :data:`QUATERNION_ROUNDING`, within :data:`QUATERNION_TOLERANCE`: checked first)."""
    off = np.abs(s.values["qnorm"] - 1.0)
    noted = np.flatnonzero(off > QUATERNION_ROUNDING)
    if not noted.size:
        return ()
    k = int(noted[np.argmax(off[noted])])
    return (
        f"{s.source}: {noted.size} of {s.rows} orientation quaternions are not of unit norm "
        f"(at most |norm - 1| = {off[k]:.3g}, at {s.unit} {int(s.index[k])}): normalised, as "
        f"tf2 does (tolerance {QUATERNION_TOLERANCE:g})",
    )


def _poses(s: Series, hint: str = "") -> tuple[str, ...]:
    """The checks of a pose series: enough samples, finite positions, unit quaternions,
    increasing times; returns the note of normalised quaternions, if any."""
    _check_count(s, f"{s.unit}s")
    _check_pose(s)
    _check_times(s, hint=hint)
    return _quaternion_note(s)


def _need_radius(s: Series, wheel_radius: float | None) -> float:
    if wheel_radius is None:
        msg = (
            f"{s.source}: sensor_msgs/msg/JointState velocities are in rad/s: set "
            "robot.wheel_radius [m] to turn them into wheel speeds"
        )
        raise ConfigError(msg)
    return wheel_radius


def _joint_velocities(
    s: Series, joints: tuple[str, str] | None, key: str, *, finite: bool = True
) -> tuple[NDArray, tuple[str, ...]]:
    """A JointState's two wheel velocities (n, 2) [rad/s] (by name, or the first two), and
    notes (a default order that looks reversed).  ``finite``: refuse a non-finite velocity (a
    reference must be finite; a log's commands may be NaN where there is none, as the last
    sample of ``sim --bag`` and the last row of ``trace.csv``)."""
    out = np.empty((s.rows, 2))
    index_of: dict[tuple[str, ...], tuple[int, int]] = {}
    notes: tuple[str, ...] = ()
    for k, (names, vel) in enumerate(zip(s.values["names"], s.values["velocity"], strict=True)):
        idx = index_of.get(names)
        if idx is None:
            idx = _joint_index(s, k, names, joints, key)
            index_of[names] = idx
            if joints is None and k == 0:
                notes = _joint_order_note(s, names)
        if vel.size <= max(idx):
            msg = (
                f"{s.where(k)}: {vel.size} velocities for {len(names)} joints, no velocity of "
                f"joint {_clip(repr(names[max(idx)]), 60)}"
            )
            raise ConfigError(msg)
        out[k] = vel[idx[0]], vel[idx[1]]
    bad = np.flatnonzero(~np.isfinite(out).all(axis=1)) if finite else ()
    if len(bad):
        k = int(bad[0])
        msg = f"{s.where(k)}: non-finite joint velocity ({out[k, 0]:g}, {out[k, 1]:g})"
        raise ConfigError(msg)
    return out, notes


def _joint_index(s: Series, k: int, names, joints, key: str) -> tuple[int, int]:
    shown = _clip(", ".join(names) or "none", 100)
    if joints is None:
        if len(names) < 2:
            msg = (
                f"{s.where(k)}: {len(names)} joint(s) ({shown}), two are needed "
                f"(right, left){key and f'; set {key}'}"
            )
            raise ConfigError(msg)
        return 0, 1
    idx = []
    for j in joints:
        if j not in names:
            msg = f"{s.where(k)}: no joint {_clip(repr(j), 60)} ({key}); its joints: {shown}"
            raise ConfigError(msg)
        idx.append(names.index(j))
    return idx[0], idx[1]


def _joint_order_note(s: Series, names) -> tuple[str, ...]:
    a, b = (n.lower() for n in names[:2])
    if "left" in a and "right" in b:
        return (
            f"{s.source}: the first two joints are {names[0]}, {names[1]}: read as right, "
            "left (the default order); set the joints [right, left] if they are not",
        )
    return ()


# -------------------------------------------------------------------- a recorded reference


@dataclass(frozen=True)
class _Window:
    series: Series
    keep: NDArray  # indices of the samples in the window
    t: NDArray  # their times [s] from the first sample of the window
    notes: tuple[str, ...]
    velocity: NDArray | None = None  # a JointState's two velocities (n, 2) [rad/s]


def _window(
    path, topic: str, joints, speed: float | None, start: float, duration: float | None
) -> _Window:
    """The reference topic's samples in the window ``[start, start + duration]`` (relative to
    its first sample), checked; for a Path timed by its stamps or by arc length / ``speed``."""
    bag = open_bag(path)
    msgtype = bag.require(topic, REFERENCE_TYPES, "a reference", "trajectory.topic")
    s = bag.series(topic)
    if speed is not None and msgtype != PATH:
        msg = (
            f"{s.source}: trajectory.speed times a nav_msgs/msg/Path by its arc length; "
            f"this topic is {msgtype} (its own times are used): leave speed out"
        )
        raise ConfigError(msg)
    if joints is not None and msgtype != JOINT_STATE:
        msg = f"{s.source}: trajectory.joints is for a sensor_msgs/msg/JointState, not {msgtype}"
        raise ConfigError(msg)
    if joints is not None and joints[0] == joints[1]:
        msg = f"trajectory.joints: two different joint names [right, left], found {list(joints)}"
        raise ConfigError(msg)
    notes = _time_note(s)
    if s.count > 1 and msgtype == PATH:
        notes += (f"{s.source}: {s.count} Path messages: the last one is the reference",)
    velocity = None
    if msgtype == JOINT_STATE:
        _check_count(s, "messages")
        velocity, more = _joint_velocities(s, joints, "trajectory.joints")
        notes += more
        _check_times(s)
        t_ns = s.t_ns
    else:
        hint = "; set trajectory.speed to time it by its arc length" if msgtype == PATH else ""
        _check_count(s, f"{s.unit}s")
        _check_pose(s)
        notes += _quaternion_note(s)
        t_ns = s.t_ns
        if msgtype == PATH and speed is not None:
            step = np.hypot(np.diff(s.values["x"]), np.diff(s.values["y"]))
            arc = np.concatenate([[0.0], np.cumsum(step)])
            t_ns = np.round(arc / speed * 1e9).astype(np.int64)
            hint = " (arc length / trajectory.speed: two poses coincide)"
        elif msgtype == PATH and not s.stamped:
            msg = (
                f"{s.source}: every pose stamp is zero: set trajectory.speed [m/s] to time "
                "the path by its arc length"
            )
            raise ConfigError(msg)
        _check_times(s, t_ns, hint)
    rel = (t_ns - t_ns[0]) * 1e-9
    covered = float(rel[-1])
    if start > covered:
        msg = f"{s.source}: trajectory.start {start:g} s is after the topic's end ({covered:g} s)"
        raise ConfigError(msg)
    first = int(np.searchsorted(rel, start - 1e-9, side="left"))
    last = rel.size - 1
    if duration is not None:
        if start + duration > covered + 1e-9:
            msg = (
                f"{s.source}: trajectory.start + duration = {start + duration:g} s is longer "
                f"than the topic covers ({covered:g} s)"
            )
            raise ConfigError(msg)
        # up to the first sample at or after the window's end (so it is covered)
        last = int(np.searchsorted(rel, rel[first] + duration - 1e-9, side="left"))
        last = min(last, rel.size - 1)
    keep = np.arange(first, last + 1)
    if keep.size < MIN_ROWS:
        msg = (
            f"{s.source}: {keep.size} {s.unit}s in the window of trajectory.start / duration, "
            f"at least {MIN_ROWS} are required"
        )
        raise ConfigError(msg)
    return _Window(s, keep, rel[keep] - rel[first], notes, velocity)


def reference_span(
    path, topic: str, *, joints=None, speed=None, start: float = 0.0, duration=None
) -> float:
    """The time the reference window covers [s] (see :func:`reference_table`)."""
    w = _window(path, topic, joints, speed, start, duration)
    return float(w.t[-1])


def reference_notes(
    path, topic: str, *, joints=None, speed=None, start: float = 0.0, duration=None
) -> tuple[str, ...]:
    """What reading the reference had to assume (receive times, the last of several Paths,
    a default joint order that looks reversed), one line each."""
    return _window(path, topic, joints, speed, start, duration).notes


def reference_table(
    path,
    topic: str,
    *,
    joints: tuple[str, str] | None = None,
    speed: float | None = None,
    start: float = 0.0,
    duration: float | None = None,
    wheel_radius: float | None = None,
) -> Table:
    """A recorded reference from a bag's ``topic``, as the CSV reader's table.

    Parameters
    ----------
    path : path
        The bag (:func:`is_bag`).
    topic : str
        A pose topic, one ``nav_msgs/msg/Path`` or a ``sensor_msgs/msg/JointState``.
    joints : (str, str), optional
        The JointState's [right, left] joint names; default its first two.
    speed : float, optional
        [m/s]: time a Path by its arc length / speed (needed when its stamps are zero).
    start, duration : float
        The window [s] from the topic's first sample (default: all of it).
    wheel_radius : float, optional
        [m]: a JointState's velocity [rad/s] x wheel_radius = wheel speed [m/s].

    Returns
    -------
    Table
        ``t,x,y`` for a pose topic or a Path, ``t,v_r_ref,v_l_ref`` for a JointState; ``t``
        from the window's first sample [s].
    """
    w = _window(path, topic, joints, speed, start, duration)
    s = w.series
    if s.msgtype == JOINT_STATE:
        wheels = w.velocity[w.keep] * _need_radius(s, wheel_radius)
        columns = {"t": w.t, "v_r_ref": wheels[:, 0], "v_l_ref": wheels[:, 1]}
    else:
        columns = {"t": w.t, "x": s.values["x"][w.keep], "y": s.values["y"][w.keep]}
    for c in columns.values():
        c.setflags(write=False)
    return Table(s.source, columns, s.index[w.keep], row_name=s.unit)


# ----------------------------------------------------------------------------- a log


@dataclass(frozen=True)
class LogTopics:
    """The topics of a bag log.  ``cmd`` None: ``/cmd_vel`` when the bag has it, else none;
    ``reference`` None: the config's trajectory (the caller's)."""

    pose: str = "/odom"
    reference: str | None = None
    cmd: str | None = None
    slip: str | None = None
    slip_estimate: str | None = None
    lateral_skid: str | None = None
    joint_state: str | None = None
    imu: str | None = None
    speed: str | None = None

    @classmethod
    def of(cls, topics: Mapping[str, str | None] | None) -> LogTopics:
        """From a mapping of role -> topic (unknown roles refused; None: the default)."""
        topics = dict(topics or {})
        unknown = sorted(set(topics) - set(LOG_ROLES))
        if unknown:
            msg = f"unknown log topic role(s) {', '.join(unknown)}; expected {', '.join(LOG_ROLES)}"
            raise UsageError(msg)
        given = {k: v for k, v in topics.items() if v is not None}
        return cls(**given)


_OPTIONS = {
    "pose": "--pose-topic",
    "reference": "--reference-topic",
    "cmd": "--cmd-topic",
    "slip": "--slip-topic",
    "slip_estimate": "--slip-estimate-topic",
    "lateral_skid": "--lateral-skid-topic",
    "joint_state": "--joint-state-topic",
    "imu": "--imu-topic",
    "speed": "--speed-topic",
}


def _on_grid(s: Series, names: tuple[str, ...], t_ns: NDArray, hold: bool) -> NDArray:
    """Columns ``names`` of ``s`` at the times ``t_ns``: the samples themselves when the times
    are the same, else held (the last sample at or before; NaN before the first) or
    interpolated linearly."""
    data = np.stack([np.asarray(s.values[n], dtype=float) for n in names], axis=-1)
    if s.t_ns.shape == t_ns.shape and np.array_equal(s.t_ns, t_ns):
        return data
    if hold:
        idx = np.searchsorted(s.t_ns, t_ns, side="right") - 1
        out = data[np.clip(idx, 0, None)]
        out[idx < 0] = np.nan
        return out
    origin = t_ns[0]
    x, xp = (t_ns - origin) * 1e-9, (s.t_ns - origin) * 1e-9
    return np.stack([np.interp(x, xp, data[:, i]) for i in range(len(names))], axis=-1)


def log_table(
    path,
    topics: LogTopics,
    *,
    wheel_base: float,
    wheel_radius: float | None = None,
    reference: Callable[[NDArray], NDArray] | None = None,
    estimate: Callable[[SensorSamples, NDArray], tuple[Mapping[str, NDArray], Iterable[str]]]
    | None = None,
) -> Table:
    """A bag log as a table in the ``trace.csv`` layout (``t,x,y,theta,x_ref,y_ref,theta_ref``
    and, when the topics give them, ``v_r,v_l`` (the pose topic's Odometry twist),
    ``v_r_cmd,v_l_cmd``, ``i_r,i_l``, ``i_r_est,i_l_est``, ``lateral_skid``), one row per
    pose message.

    Parameters
    ----------
    path : path
        The bag.
    topics : LogTopics
        Which topic serves which role.
    wheel_base : float
        b [m], for Twist commands and the Odometry twist.
    wheel_radius : float, optional
        [m], for JointState commands.
    reference : callable, optional
        ``reference(t)`` -> (n, 3) reference poses at the log's times ``t`` [s] (from its
        first pose): the reference when ``topics.reference`` is None.
    estimate : callable, optional
        ``estimate(samples, t_ns)`` -> (columns (each (n,)), notes): a slip estimator run on
        the raw sensor topics (``topics.joint_state``, ``imu``, ``speed``:
        :data:`SENSOR_ROLES`), read into a
        :class:`~slipbench.closedloop.estimators.replay.SensorSamples` with stamps from the
        log's first pose, at the log's times ``t_ns`` [ns] from it (the experiments' call:
        ``i_r_est, i_l_est, i_r_bound, i_l_bound``).  Needed when a sensor topic is given.

    Notes
    -----
    The other topics are put on the pose topic's times: the samples themselves when their
    times are the same; a reference pose interpolated linearly (pose samples outside the
    reference's time are dropped, which a note says); commands and slips held (the last
    message at or before each pose; none before the first: n/a for that sample), a physical
    plant's sideways skid (``lateral_skid``, x of a Vector3Stamped [m/s]) too.
    """
    bag = open_bag(path)
    roles = {
        "pose": topics.pose,
        "reference": topics.reference,
        "cmd": topics.cmd,
        "slip": topics.slip,
        "slip_estimate": topics.slip_estimate,
        "lateral_skid": topics.lateral_skid,
        **{role: getattr(topics, role) for role in SENSOR_ROLES},
    }
    _check_sensor_roles(roles, estimate)
    if roles["cmd"] is None and "/cmd_vel" in bag.topics:
        roles["cmd"] = "/cmd_vel"
    roles = {k: v for k, v in roles.items() if v is not None}
    for a, b in (("pose", "reference"), ("slip", "slip_estimate")):
        if a in roles and roles.get(b) == roles[a]:  # a topic against itself: a perfect score
            msg = (
                f"{_OPTIONS[a]} and {_OPTIONS[b]} name the same topic {_topic(roles[a])}: it would "
                f"be scored against itself; give the {b.replace('_', ' ')}'s own topic"
            )
            if b == "reference":
                msg += " (or none: the config's trajectory)"
            raise UsageError(msg)
    types = {
        k: bag.require(t, LOG_ROLES[k], f"the log's {k}", _OPTIONS[k]) for k, t in roles.items()
    }
    for role in ("cmd", "joint_state"):
        if types.get(role) == JOINT_STATE and wheel_radius is None:
            msg = (
                f"{bag.source}: topic {_topic(roles[role])}: sensor_msgs/msg/JointState "
                "velocities are in rad/s: set robot.wheel_radius [m] to turn them into wheel "
                "speeds"
            )
            raise ConfigError(msg)
    if "reference" not in roles and reference is None:
        msg = f"{bag.source}: a reference is needed: give --reference-topic"
        raise ConfigError(msg)
    bag.load(roles.values())
    pose = bag.series(roles["pose"])
    notes = _poses(pose) + _time_note(pose)
    t_ns = pose.t_ns
    keep = np.arange(pose.rows)
    ref_xyt = None
    if "reference" in roles:
        ref = bag.series(roles["reference"])
        if ref.msgtype == PATH:
            if not ref.stamped:
                msg = f"{ref.source}: every pose stamp is zero: a log's reference needs times"
                raise ConfigError(msg)
        else:
            notes += _time_note(ref)
        notes += _poses(ref)
        inside = (t_ns >= ref.t_ns[0]) & (t_ns <= ref.t_ns[-1])
        keep = np.flatnonzero(inside)
        if keep.size < MIN_ROWS:
            msg = (
                f"{pose.source}: {keep.size} poses within the time of the reference "
                f"{_topic(roles['reference'])}, at least {MIN_ROWS} are required (do they share "
                "a clock?)"
            )
            raise ConfigError(msg)
        if keep.size < pose.rows:
            notes += (
                f"{pose.source}: {pose.rows - keep.size} of {pose.rows} poses lie outside the "
                f"time of the reference {_topic(roles['reference'])} and are left out",
            )
        ref_xyt = _on_grid(ref, ("x", "y", "theta"), t_ns[keep], hold=False)
    grid = t_ns[keep]
    t = (grid - grid[0]) * 1e-9
    if ref_xyt is None:
        ref_xyt = np.asarray(reference(t), dtype=float)
    columns = {
        "t": t,
        "x": pose.values["x"][keep],
        "y": pose.values["y"][keep],
        "theta": pose.values["theta"][keep],
        "x_ref": ref_xyt[:, 0],
        "y_ref": ref_xyt[:, 1],
        "theta_ref": ref_xyt[:, 2],
    }
    if pose.msgtype == ODOMETRY:
        wheels = wheels_from_v_omega(pose.values["v"][keep], pose.values["omega"][keep], wheel_base)
        columns["v_r"], columns["v_l"] = wheels[:, 0], wheels[:, 1]
    if "cmd" in roles:
        cmd, more = _commands(bag.series(roles["cmd"]), grid, wheel_base, wheel_radius)
        columns["v_r_cmd"], columns["v_l_cmd"] = cmd[:, 0], cmd[:, 1]
        notes += more
    held = (
        ("slip", ("x", "y"), ("i_r", "i_l")),
        ("slip_estimate", ("x", "y"), ("i_r_est", "i_l_est")),
        ("lateral_skid", ("x",), ("lateral_skid",)),
    )
    for role, fields, names in held:
        if role in roles:
            s = bag.series(roles[role])
            _check_times(s)
            notes += _time_note(s)
            values = _on_grid(s, fields, grid, hold=True)
            for i, name in enumerate(names):
                columns[name] = values[:, i]
    if "joint_state" in roles:
        samples, more = _sensor_samples(bag, roles, grid[0], wheel_radius)
        notes += more
        estimated, more = estimate(samples, grid - grid[0])
        columns.update(estimated)
        notes += tuple(f"{pose.source}: {note}" for note in more)
    for c in columns.values():
        c.setflags(write=False)
    return Table(pose.source, columns, pose.index[keep], row_name="message", notes=notes)


def _check_sensor_roles(roles: Mapping[str, str | None], estimate) -> None:
    """The raw sensor topics a slip estimator can run on: the wheel speeds and a gyro or a
    speed, without a recorded estimate beside them (UsageError naming the options)."""
    given = [r for r in SENSOR_ROLES if roles.get(r) is not None]
    if not given:
        return
    if roles.get("slip_estimate") is not None:
        msg = (
            f"{_OPTIONS['slip_estimate']} and {', '.join(_OPTIONS[r] for r in given)}: the slip "
            "estimate is either recorded or estimated from the sensor topics; give one of them"
        )
        raise UsageError(msg)
    if "joint_state" not in given:
        msg = (
            f"{', '.join(_OPTIONS[r] for r in given)}: the slip estimator needs the wheel "
            f"speeds too: give {_OPTIONS['joint_state']}"
        )
        raise UsageError(msg)
    if given == ["joint_state"]:
        msg = (
            f"{_OPTIONS['joint_state']} alone: the slip is observable from the wheel speeds "
            f"with a yaw rate or a ground speed: give {_OPTIONS['imu']} or {_OPTIONS['speed']}"
        )
        raise UsageError(msg)
    if estimate is None:  # pragma: no cover - the experiments pass it
        msg = "raw sensor topics need a slip estimator to run on them"
        raise UsageError(msg)


def _sensor_values(s: Series, names: tuple[str, ...]) -> NDArray:
    """Columns ``names`` of a sensor series (n, len(names)), refusing the first non-finite."""
    data = np.stack([np.asarray(s.values[n], dtype=float) for n in names], axis=-1)
    bad = np.flatnonzero(~np.isfinite(data).all(axis=1))
    if bad.size:
        k = int(bad[0])
        shown = ", ".join(f"{v:g}" for v in data[k])
        msg = f"{s.where(k)}: non-finite sensor value ({shown})"
        raise ConfigError(msg)
    return data


def _sensor_samples(
    bag: Bag, roles: Mapping[str, str], origin: int, wheel_radius: float
) -> tuple[SensorSamples, tuple[str, ...]]:
    """The raw sensor topics as :class:`~slipbench.closedloop.estimators.replay.SensorSamples`
    (stamps [ns] from ``origin``, the log's first pose), checked: enough messages, increasing
    times, finite values; and the notes of reading them."""
    from slipbench.closedloop.estimators.replay import SensorSamples

    notes: tuple[str, ...] = ()
    out: dict[str, NDArray | None] = {}
    for role in SENSOR_ROLES:
        if roles.get(role) is None:
            out[f"{_FIELD_OF[role]}_t"] = out[_FIELD_OF[role]] = None
            continue
        s = bag.series(roles[role])
        _check_count(s, "messages")
        _check_times(s)
        notes += _time_note(s)
        if role == "joint_state":
            velocity, more = _joint_velocities(s, None, "")
            notes += more
            values = velocity * wheel_radius
        else:
            values = _sensor_values(s, ("omega",) if role == "imu" else ("v",))[:, 0]
        out[f"{_FIELD_OF[role]}_t"] = s.t_ns - origin
        out[_FIELD_OF[role]] = values
    return SensorSamples(**out), notes


#: The :class:`~slipbench.closedloop.estimators.replay.SensorSamples` field of each sensor role.
_FIELD_OF = {"joint_state": "wheel", "imu": "gyro", "speed": "speed"}


def _commands(
    s: Series, grid: NDArray, wheel_base: float, wheel_radius: float | None
) -> tuple[NDArray, tuple[str, ...]]:
    """Commanded wheel speeds (n, 2) [m/s] on the pose times ``grid`` (held), and notes."""
    _check_times(s)
    notes = _time_note(s)
    if s.msgtype == JOINT_STATE:
        velocity, more = _joint_velocities(s, None, "", finite=False)
        wheels = velocity * _need_radius(s, wheel_radius)
        columns = {"r": wheels[:, 0], "l": wheels[:, 1]}
        held = Series(s.source, s.topic, s.msgtype, s.t_ns, s.index, columns)
        return _on_grid(held, ("r", "l"), grid, hold=True), notes + more
    if s.msgtype == VECTOR3_STAMPED:
        return _on_grid(s, ("x", "y"), grid, hold=True), notes
    vw = _on_grid(s, ("v", "omega"), grid, hold=True)
    return wheels_from_v_omega(vw[:, 0], vw[:, 1], wheel_base), notes
