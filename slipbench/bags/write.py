"""Simulated runs as a ROS 2 bag (rosbag2: MCAP or SQLite 3), for Foxglove, PlotJuggler, rqt_bag
and ``ros2 bag play``; written with :mod:`rosbags` (no ROS installation), ROS 2 Humble message
types, CDR.

What a bag holds (:func:`~slipbench.bags.layout.topic_table`; the reader,
:mod:`slipbench.bags.read`, of ``slipbench score`` and ``trajectory.kind: rosbag`` reads the same
layout):

- per controller, run 0 on ``/<controller>/...`` and every further run ``k`` on
  ``/<controller>/run<k>/...``: ``odom`` (true pose, twist of the applied wheel speeds),
  ``wheel_cmd`` (the commanded wheel speeds), ``slip_estimate``, ``slip`` (the true slip) and
  ``error`` (the true error (6)); a physical plant's run (``simulation.plant: traction |
  mujoco``, whose ``slip`` is measured) also ``lateral_skid`` (its sideways skid speed [m/s],
  Vector3Stamped x), and its ``/metadata`` says so (``physics_topics``); a kinematic plant's
  bag is as it was before that topic existed;
- ``/reference/odom`` and one ``/reference/path``; ``/tf`` (run 0: ``odom`` to each robot's
  ``base_link``); one ``/metadata`` (JSON, also in ``metadata.yaml``'s ``custom_data``).

Stamps are simulated time: sample ``k`` (0 .. N) is stamped ``t_k`` in integer nanoseconds
(``round(t * 1e9)``), in the header and as the receive time, so a bag starts at 0 s (1970-01-01
in a viewer's wall-clock display).  Every run-stamped topic has one message per sample, N + 1;
a value that belongs to a step (commands, slip, the twist) is NaN in the last one, as in
``trace.csv``'s last row.

The numerics are batched: the messages of a topic are built from one serialized template whose
value bytes are overwritten for every sample of a chunk at once (:class:`_Layout`), not one
message object a sample, the ``/reference/path`` too; only the write of each message into the
storage is a loop.  The chunks (:data:`CHUNK_BYTES` of messages) are built as they are written,
so memory stays a few MB above the traces however long the run.
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slipbench.bags.layout import (
    BAG_VERSION,
    CUSTOM_DATA,
    FIXED_FRAME,
    FORMAT,
    JOINT_STATE,
    METADATA_FILE,
    METADATA_TOPIC,
    NS_PER_S,
    ODOMETRY,
    PATH,
    PHYSICS_RUN_TOPICS,
    REFERENCE_ODOM,
    REFERENCE_PATH,
    RUN_TOPICS,
    STAMP,
    STORAGES,
    STRING,
    TF_MESSAGE,
    TF_TOPIC,
    VECTOR3_STAMPED,
    WHEEL_JOINTS,
    run_prefix,
    topic_table,
    typestore,
)
from slipbench.closedloop.traces import Traces
from slipbench.errors import OutputError, UsageError
from slipbench.io import check_place, json_text, staged_directory

__all__ = ["bag_target", "check_wheel_radius", "write_bag"]

#: The messages are built and written about this many bytes at a time (a chunk of samples of
#: every topic), so a bag of 10^6 samples never holds all its messages in memory.
CHUNK_BYTES = 16 * 2**20


def bag_target(path: Path | str, storage: str | None = None, *, force: bool = False):
    """The rosbag2 directory and storage that ``--bag path [--bag-storage storage]`` mean.

    A rosbag2 is a directory (``metadata.yaml`` and one storage file named after it): a path
    ending in ``.mcap`` or ``.db3`` names the directory without that suffix (``out/run.mcap``
    is the directory ``out/run`` holding ``run.mcap``), and sets the storage when none is
    given; any other path is the directory itself (storage default ``mcap``).  An existing
    directory is refused unless ``force``, and even then only when it is a rosbag2 (a
    ``metadata.yaml`` and files only), so ``--force`` cannot remove a directory of other files.

    Returns
    -------
    (Path, str)
        The directory and the storage (a key of :data:`~slipbench.bags.layout.STORAGES`).

    Raises
    ------
    UsageError
        For an unknown storage, or a suffix of the other storage.
    OutputError
        When the directory exists (without ``force``), is not a rosbag2, or is a file.
    """
    path = Path(path)
    if storage is not None and storage not in STORAGES:
        msg = f"--bag-storage {storage!r}: expected one of {', '.join(STORAGES)}"
        raise UsageError(msg)
    by_suffix = {suffix: name for name, suffix in STORAGES.items()}
    implied = by_suffix.get(path.suffix.lower())
    if implied is not None:
        if storage is not None and storage != implied:
            msg = (
                f"--bag {path}: a {path.suffix} name with --bag-storage {storage}; "
                f"name it {path.with_suffix(STORAGES[storage]).name} or drop the suffix"
            )
            raise UsageError(msg)
        path = path.with_suffix("")
    if not path.name or path.name in (".", ".."):
        msg = f"--bag {path}: expected the name of a bag directory"
        raise UsageError(msg)
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        msg = f"--bag: {path} exists and is not a directory"
        raise OutputError(msg)
    check_place(path)  # the nearest existing ancestor must take a new directory
    if path.exists():
        if not force:
            msg = f"--bag: {path} exists already (give --force to replace it)"
            raise OutputError(msg)
        if not _is_rosbag2(path):
            msg = f"--bag: {path} is a directory that is not a rosbag2; not replacing it"
            raise OutputError(msg)
    return path, storage or implied or "mcap"


def _is_rosbag2(path: Path) -> bool:
    """A ``metadata.yaml`` and regular files only (what a rosbag2 writer makes)."""
    try:
        entries = list(path.iterdir())
    except OSError:
        return False
    names = {p.name for p in entries}
    return METADATA_FILE in names and all(p.is_file() and not p.is_symlink() for p in entries)


# -- CDR messages from a template -----------------------------------------------------------

#: Stamp sentinels: unique bit patterns a template carries where a stamp's sec and nanosec go.
_SEC, _NSEC = 0x13579BDF, 0x2468ACE0
#: Their bytes, where a template's stamps lie.
_STAMP_MARK = struct.pack("<" + STAMP, _SEC, _NSEC)


def _sentinels(n: int) -> list[float]:
    """``n`` floats whose 8-byte patterns are distinct and unlike any other template bytes."""
    return [float(np.pi * 1.0e7 + 0.1234567 * (i + 1)) for i in range(n)]


def _offsets(raw: bytes, pattern: bytes) -> list[int]:
    out, at = [], raw.find(pattern)
    while at >= 0:
        out.append(at)
        at = raw.find(pattern, at + 1)
    return out


@dataclass(frozen=True)
class _Layout:
    """The serialized bytes of a message type with fixed strings and sequence lengths, and where
    its stamps and varying float64 fields lie, so a batch of messages is one array operation.

    ``make(sec, nanosec, values)`` builds the message object (the typestore's classes) with
    ``values`` in the varying fields; the offsets are found by serializing it once with
    sentinel values (each float must occur exactly once; every stamp of the message takes the
    same value).
    """

    template: NDArray
    stamp_offsets: tuple[tuple[int, int], ...]
    value_offsets: tuple[int, ...]

    @classmethod
    def of(cls, typestore, msgtype: str, make: Callable[[int, int, Sequence[float]], Any], n: int):
        marks = _sentinels(n)
        raw = bytes(typestore.serialize_cdr(make(_SEC, _NSEC, marks), msgtype, little_endian=True))
        values = []
        for mark in marks:
            found = _offsets(raw, struct.pack("<d", mark))
            if len(found) != 1:  # a layout this module cannot patch: a programming error
                msg = f"{msgtype}: a template value occurs {len(found)} times"
                raise RuntimeError(msg)
            values.append(found[0])
        secs = _offsets(raw, _STAMP_MARK)
        stamps = tuple((at, at + 4) for at in secs)
        template = np.frombuffer(raw, dtype=np.uint8).copy()
        return cls(template, stamps, tuple(values))

    def block(self, ns: NDArray, values: NDArray) -> bytes:
        """The serialized messages of the rows, one after the other: stamps ``ns`` (n,) [ns],
        ``values`` (n, fields)."""
        n, size = len(ns), self.template.size
        buf = np.broadcast_to(self.template, (n, size)).copy()
        sec = (ns // NS_PER_S).astype("<i4")
        nsec = (ns % NS_PER_S).astype("<u4")
        for s, ns_at in self.stamp_offsets:
            buf[:, s : s + 4] = sec.view(np.uint8).reshape(n, 4)
            buf[:, ns_at : ns_at + 4] = nsec.view(np.uint8).reshape(n, 4)
        floats = np.ascontiguousarray(values, dtype="<f8")
        for j, at in enumerate(self.value_offsets):
            buf[:, at : at + 8] = floats[:, j : j + 1].view(np.uint8)
        return buf.tobytes()

    def pack(self, ns: NDArray, values: NDArray) -> list[bytes]:
        """One serialized message per row: stamps ``ns`` (n,) [ns], ``values`` (n, fields)."""
        raw, size = self.block(ns, values), self.template.size
        return [raw[i * size : (i + 1) * size] for i in range(len(ns))]

    @classmethod
    def within(cls, element: bytes, n: int) -> _Layout:
        """The layout of one serialized element of a sequence (a message's bytes from where
        the element starts), its stamp and value offsets found by the sentinels."""
        values = []
        for mark in _sentinels(n):
            found = _offsets(element, struct.pack("<d", mark))
            if len(found) != 1:  # pragma: no cover - a programming error
                msg = f"a template value occurs {len(found)} times in a sequence element"
                raise RuntimeError(msg)
            values.append(found[0])
        stamps = tuple((at, at + 4) for at in _offsets(element, _STAMP_MARK))
        return cls(np.frombuffer(element, dtype=np.uint8).copy(), stamps, tuple(values))


class _Messages:
    """Builders of the message types a bag holds, over one typestore."""

    def __init__(self, typestore) -> None:
        self.ts = typestore
        self.t = typestore.types
        self._cov = np.zeros(36)

    def stamp(self, sec: int, nsec: int, frame: str):
        return self.t["std_msgs/msg/Header"](
            self.t["builtin_interfaces/msg/Time"](sec, nsec), frame
        )

    def pose(self, x, y, qz, qw):
        g = self.t
        return g["geometry_msgs/msg/Pose"](
            g["geometry_msgs/msg/Point"](x, y, 0.0),
            g["geometry_msgs/msg/Quaternion"](0.0, 0.0, qz, qw),
        )

    def odometry(self, child: str):
        """Odometry in :data:`FIXED_FRAME`; values x, y, qz, qw, v, omega."""
        g = self.t
        vec = g["geometry_msgs/msg/Vector3"]

        def make(sec, nsec, v):
            return g[ODOMETRY](
                self.stamp(sec, nsec, FIXED_FRAME),
                child,
                g["geometry_msgs/msg/PoseWithCovariance"](self.pose(*v[:4]), self._cov),
                g["geometry_msgs/msg/TwistWithCovariance"](
                    g["geometry_msgs/msg/Twist"](vec(v[4], 0.0, 0.0), vec(0.0, 0.0, v[5])),
                    self._cov,
                ),
            )

        return _Layout.of(self.ts, ODOMETRY, make, 6)

    def vector3(self, frame: str, n: int = 3):
        """Vector3Stamped; values x, y (, z; else z = 0)."""
        g = self.t

        def make(sec, nsec, v):
            xyz = [*v, *([0.0] * (3 - n))]
            return g[VECTOR3_STAMPED](
                self.stamp(sec, nsec, frame), g["geometry_msgs/msg/Vector3"](*xyz)
            )

        return _Layout.of(self.ts, VECTOR3_STAMPED, make, n)

    def joint_state(self, frame: str):
        """JointState of :data:`WHEEL_JOINTS`; values their velocities [rad/s]."""
        g = self.t

        def make(sec, nsec, v):
            empty = np.zeros(0)
            return g[JOINT_STATE](
                self.stamp(sec, nsec, frame), list(WHEEL_JOINTS), empty, np.array(v), empty
            )

        return _Layout.of(self.ts, JOINT_STATE, make, 2)

    def transforms(self, children: Sequence[str], sec, nsec, values: Sequence[Sequence[float]]):
        g = self.t
        vec, quat = g["geometry_msgs/msg/Vector3"], g["geometry_msgs/msg/Quaternion"]
        return g[TF_MESSAGE](
            [
                g["geometry_msgs/msg/TransformStamped"](
                    self.stamp(sec, nsec, FIXED_FRAME),
                    child,
                    g["geometry_msgs/msg/Transform"](vec(x, y, 0.0), quat(0.0, 0.0, qz, qw)),
                )
                for child, (x, y, qz, qw) in zip(children, values, strict=True)
            ]
        )

    def tf(self, children: Sequence[str]):
        """TFMessage of one transform per child; values x, y, qz, qw of each in turn."""

        def make(sec, nsec, v):
            return self.transforms(children, sec, nsec, np.reshape(v, (-1, 4)))

        return _Layout.of(self.ts, TF_MESSAGE, make, 4 * len(children))

    def serialize(self, msg, msgtype: str) -> bytes:
        return bytes(self.ts.serialize_cdr(msg, msgtype, little_endian=True))

    def path(self, ns: NDArray, values: NDArray) -> bytes:
        """One ``nav_msgs/msg/Path`` (stamped ``ns[0]``) of a PoseStamped per row (stamp
        ``ns``, values x, y, qz, qw), serialized from templates: the bytes rosbags' serializer
        makes of it, without a message object per pose (a Path of 10^6 poses is 80 MB of bytes,
        not gigabytes of objects).  The first pose may be aligned differently from the others,
        which all have the same layout."""
        g = self.t
        sec, nsec = divmod(int(ns[0]), NS_PER_S) if len(ns) else (0, 0)
        marks = _sentinels(4)

        def of(k: int) -> bytes:
            pose = g["geometry_msgs/msg/PoseStamped"](
                self.stamp(_SEC, _NSEC, FIXED_FRAME), self.pose(*marks)
            )
            return self.serialize(g[PATH](self.stamp(sec, nsec, FIXED_FRAME), [pose] * k), PATH)

        raws = [of(k) for k in range(4)]
        head = len(raws[0])  # the header, then the sequence length (uint32) of the poses
        first, other = raws[1][head:], raws[2][len(raws[1]) :]
        if len(raws[3]) - len(raws[2]) != len(other):  # pragma: no cover - a programming error
            msg = "nav_msgs/msg/Path: the poses after the first are not of one layout"
            raise RuntimeError(msg)
        n = len(ns)
        out = bytearray(raws[0])
        struct.pack_into("<I", out, head - 4, n)
        if n:
            out += _Layout.within(first, 4).block(ns[:1], values[:1])
            out += _Layout.within(other, 4).block(ns[1:], values[1:])
        return bytes(out)


# -- the numbers of each topic ----------------------------------------------------------------


def _quat_pose(pose: NDArray) -> NDArray:
    """(n, 3) poses -> (n, 4) ``x, y, qz, qw`` (rotation about z by theta)."""
    half = 0.5 * pose[:, 2]
    return np.column_stack([pose[:, 0], pose[:, 1], np.sin(half), np.cos(half)])


def _twist(wheels: NDArray, wheel_base: float) -> NDArray:
    """(n, 2) right/left wheel speeds -> (n, 2) ``v, omega`` (NaN stays NaN)."""
    return np.column_stack(
        [0.5 * (wheels[:, 0] + wheels[:, 1]), (wheels[:, 0] - wheels[:, 1]) / wheel_base]
    )


def _rows(values: NDArray, lo: int, hi: int) -> NDArray:
    """Rows ``lo .. hi - 1`` of per-step (N, k) or per-sample (N + 1, k) ``values``, NaN in the
    rows past its end (a step's value at sample N, as in trace.csv's last row)."""
    out = np.full((hi - lo, values.shape[1]), np.nan)
    part = values[lo:hi]
    out[: len(part)] = part
    return out


def stamps_ns(t: NDArray) -> NDArray:
    """Simulated times [s] as integer nanoseconds (``round(t * 1e9)``)."""
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


@dataclass(frozen=True)
class _Stream:
    """The messages of one topic: one per sample, built ``pack(lo, hi)`` for the samples
    ``lo .. hi - 1`` when they are written (each of ``size`` bytes); or, ``at`` not None, the
    one ``message`` at sample ``at``."""

    topic: str
    msgtype: str
    pack: Callable[[int, int], list[bytes]] | None = None
    size: int = 0
    message: bytes = b""
    at: int | None = None


def _every(
    topic: str, msgtype: str, layout: _Layout, ns: NDArray, values: Callable[[int, int], NDArray]
) -> _Stream:
    """A topic of one message per sample: ``layout`` with ``values(lo, hi)``, the rows of the
    samples ``lo .. hi - 1`` (computed when they are written, not held for every sample)."""

    def pack(lo: int, hi: int) -> list[bytes]:
        return layout.pack(ns[lo:hi], values(lo, hi))

    return _Stream(topic, msgtype, pack, layout.template.size)


def _run_streams(
    m: _Messages,
    tr: Traces,
    run: int,
    prefix: str,
    ns: NDArray,
    wheel_base: float,
    wheel_radius: float | None,
) -> list[_Stream]:
    """The five topics of one run of one controller, under ``prefix`` (its body frame is
    ``<prefix>/base_link`` without the leading slash), and a physical plant's
    :data:`~slipbench.bags.layout.PHYSICS_RUN_TOPICS` (``tr.lateral_skid`` set)."""
    child = f"{prefix[1:]}/base_link"
    xy = m.vector3(child, 2)

    def odom(lo, hi):
        wheels = _rows(tr.wheels[:, run], lo, hi)
        return np.column_stack([_quat_pose(tr.pose[lo:hi, run]), _twist(wheels, wheel_base)])

    def cmd(lo, hi):
        return _rows(tr.cmd[:, run], lo, hi)

    def joint_cmd(lo, hi):
        return _rad_per_s(_rows(tr.cmd[:, run], lo, hi), wheel_radius)

    if wheel_radius is None:
        cmd_type, cmd_layout, cmd_values = VECTOR3_STAMPED, xy, cmd
    else:
        cmd_type, cmd_layout, cmd_values = JOINT_STATE, m.joint_state(child), joint_cmd
    per_topic = [  # in the order of RUN_TOPICS
        (ODOMETRY, m.odometry(child), odom),
        (cmd_type, cmd_layout, cmd_values),
        (VECTOR3_STAMPED, xy, lambda lo, hi: _rows(tr.slip_est[:, run], lo, hi)),
        (VECTOR3_STAMPED, xy, lambda lo, hi: _rows(tr.slip[:, run], lo, hi)),
        (VECTOR3_STAMPED, m.vector3(child, 3), lambda lo, hi: tr.e_true[lo:hi, run]),
    ]
    names = RUN_TOPICS
    if tr.lateral_skid is not None:  # a physical plant: its measured sideways skid
        names = (*RUN_TOPICS, *PHYSICS_RUN_TOPICS)
        skid = tr.lateral_skid[:, run, None]
        per_topic.append((VECTOR3_STAMPED, m.vector3(child, 1), lambda lo, hi: _rows(skid, lo, hi)))
    return [
        _every(f"{prefix}/{name}", msgtype, layout, ns, values)
        for name, (msgtype, layout, values) in zip(names, per_topic, strict=True)
    ]


def _rad_per_s(rim: NDArray, wheel_radius: float) -> NDArray:
    """Rim speeds [m/s] / ``wheel_radius`` [m]; an OutputError (nothing is published) when a
    finite speed does not give a finite one (checked before the simulation for v^M:
    :func:`check_wheel_radius`; a command of the law may exceed v^M)."""
    with np.errstate(over="ignore", under="ignore"):
        out = rim / wheel_radius
    bad = np.isfinite(rim) & ~np.isfinite(out)
    if bad.any():
        v = float(rim[bad][0])
        msg = (
            f"cannot write the bag: wheel_cmd {v:g} m/s / robot.wheel_radius {wheel_radius:g} m "
            "overflows a float64 in rad/s; set a physical wheel radius"
        )
        raise OutputError(msg)
    return out


#: The wheel speeds [rad/s] a bag's JointState commands may reach at v^M (beyond, a float64
#: overflows or loses its precision to underflow).
RAD_PER_S_RANGE = (1e-300, 1e300)


def check_wheel_radius(wheel_radius: float | None, max_wheel_speed: float) -> None:
    """Refuse, before any simulation, a ``robot.wheel_radius`` [m] whose rad/s wheel commands
    (rim speed / wheel radius) at v^M = ``max_wheel_speed`` [m/s] are outside
    :data:`RAD_PER_S_RANGE` (``1e-308`` m overflowed to inf with a RuntimeWarning).

    Raises
    ------
    UsageError
        Naming the radius, v^M and what they give.
    """
    if wheel_radius is None:
        return
    with np.errstate(over="ignore", under="ignore"):
        rate = float(np.float64(max_wheel_speed) / np.float64(wheel_radius))
    lo, hi = RAD_PER_S_RANGE
    if not lo <= rate <= hi:
        msg = (
            f"--bag with robot.wheel_radius {wheel_radius:g} m: its wheel_cmd in rad/s (rim "
            f"speed / wheel_radius) would be {rate:g} rad/s at v^M = {max_wheel_speed:g} m/s, "
            f"outside [{lo:g}, {hi:g}]; set a physical wheel radius"
        )
        raise UsageError(msg)


def _tf_stream(m: _Messages, traces: Mapping[str, Traces], ns: NDArray) -> _Stream:
    """``/tf`` of run 0: every robot and the reference, one message a sample (a robot whose
    pose is not finite, after a divergence, is left out of that sample's message)."""
    first = next(iter(traces.values()))
    children = [f"{name}/base_link" for name in traces] + ["reference/base_link"]
    poses = [tr.pose[:, 0] for tr in traces.values()] + [first.ref_pose]
    layout = m.tf(children)

    def pack(lo: int, hi: int) -> list[bytes]:
        values = np.concatenate([_quat_pose(p[lo:hi]) for p in poses], axis=1)  # (n, 4 x ...)
        messages = layout.pack(ns[lo:hi], values)
        finite = np.isfinite(values).reshape(hi - lo, len(children), 4).all(axis=2)
        for k in np.flatnonzero(~finite.all(axis=1)):  # the rare samples after a divergence
            keep = np.flatnonzero(finite[k])
            sec, nsec = divmod(int(ns[lo + k]), NS_PER_S)
            msg = m.transforms(
                [children[i] for i in keep], sec, nsec, [values[k, 4 * i : 4 * i + 4] for i in keep]
            )
            messages[k] = m.serialize(msg, TF_MESSAGE)
        return messages

    return _Stream(TF_TOPIC, TF_MESSAGE, pack, layout.template.size)


def _reference_streams(m: _Messages, tr: Traces, ns: NDArray, wheel_base: float) -> list[_Stream]:
    def ref(lo, hi):
        wheels = _twist(_rows(tr.ref_wheels, lo, hi), wheel_base)
        return np.column_stack([_quat_pose(tr.ref_pose[lo:hi]), wheels])

    odom = _every(REFERENCE_ODOM, ODOMETRY, m.odometry("reference/base_link"), ns, ref)
    path = m.path(ns, _quat_pose(tr.ref_pose))
    return [odom, _Stream(REFERENCE_PATH, PATH, message=path, at=0)]


def _writer(path: Path, storage: str):
    """A :class:`rosbags.rosbag2.Writer` of ``storage`` whose ``write`` skips rosbags' check
    that the connection is one of the writer's (``connection in self.connections``: a scan of
    dataclass comparisons per message, half the write time of a bag with the hundreds of
    topics of a compare); every connection here comes from the writer itself."""
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

    class _Writer(Writer):
        def write(self, connection, timestamp: int, data) -> None:
            self.storage.write(connection, timestamp, data)
            self.counts[connection.id] += 1
            self.min_timestamp = min(timestamp, self.min_timestamp)
            self.max_timestamp = max(timestamp, self.max_timestamp)

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = _Writer(path, version=BAG_VERSION, storage_plugin=plugin)
    if storage == "mcap":  # zstd chunks: every MCAP reader (Foxglove, ros2 bag, mcap) has it
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    return writer


def _write(path: Path, storage: str, typestore, streams: Sequence[_Stream], ns, meta, text):
    """Write ``streams`` into a new rosbag2 ``path``, message by message in time order, the
    messages of every topic built :data:`CHUNK_BYTES` at a time (never all at once)."""
    writer = _writer(path, storage)
    for key, name in CUSTOM_DATA.items():
        if key in meta:
            writer.set_custom_data(name, str(meta[key]))
    writer.set_custom_data("slipbench.metadata", text)
    with writer:
        conns = [writer.add_connection(s.topic, s.msgtype, typestore=typestore) for s in streams]
        every = [(c, s) for c, s in zip(conns, streams, strict=True) if s.at is None]
        single = [(c, s) for c, s in zip(conns, streams, strict=True) if s.at is not None]
        stamps = ns.tolist()
        per_sample = max(sum(s.size for _, s in every), 1)
        chunk = max(1, CHUNK_BYTES // per_sample)
        for lo in range(0, len(stamps), chunk):
            hi = min(lo + chunk, len(stamps))
            packed = [(conn, s.pack(lo, hi)) for conn, s in every]
            for k in range(lo, hi):  # in time order, as a recorder writes
                stamp = stamps[k]
                for conn, s in single:
                    if s.at == k:
                        writer.write(conn, stamp, s.message)
                for conn, messages in packed:
                    writer.write(conn, stamp, messages[k - lo])
            del packed


def _runs_of(traces: Mapping[str, Traces], runs: int | None) -> int:
    kept = min(tr.runs for tr in traces.values())
    return kept if runs is None else min(kept, runs)


def write_bag(
    path: Path | str,
    traces: Mapping[str, Traces],
    *,
    wheel_base: float,
    metadata: Mapping[str, Any],
    storage: str = "mcap",
    wheel_radius: float | None = None,
    runs: int | None = None,
    replace: bool = False,
) -> dict[str, Any]:
    """Write the runs of ``traces`` as the rosbag2 directory ``path``, all or nothing
    (:func:`slipbench.io.staged_directory`: an existing ``path`` is refused unless ``replace``;
    on any failure nothing is left and an old ``path`` is as it was).

    Parameters
    ----------
    path : Path
        The rosbag2 directory to create; its storage file is ``<name>.mcap`` or ``<name>.db3``.
    traces : mapping of str to Traces
        Per controller, its traces (the same scenario: the reference is the first's).
    wheel_base : float
        b [m] of the twists (the design's, which the reference and the laws use).
    metadata : mapping
        Provenance (config, seed, config_sha256, slipbench version, ...); the bag's own keys
        (``sample_time``, ``controllers``, ``runs``, ``topics``, ``wheel_cmd``, ...) are added.
    storage : {"mcap", "sqlite3"}
        The storage plugin.
    wheel_radius : float or None
        ``robot.wheel_radius`` [m]: ``wheel_cmd`` is a JointState in rad/s when given, else a
        Vector3Stamped in m/s.
    runs : int or None
        At most this many runs per controller (default: every run of ``traces``).
    replace : bool
        Replace an existing ``path`` (check it is a bag first: :func:`bag_target`).

    Returns
    -------
    dict
        The metadata written (``/metadata`` and ``custom_data``).

    Notes
    -----
    Traces of a physical plant (``lateral_skid`` set) add the topic ``lateral_skid`` per run
    (:data:`~slipbench.bags.layout.PHYSICS_RUN_TOPICS`): x = the sideways skid speed [m/s] of
    the sample (NaN at sample N, as every per-step value), y = z = 0.
    """
    if storage not in STORAGES:
        msg = f"bag storage {storage!r}: expected one of {', '.join(STORAGES)}"
        raise UsageError(msg)
    if not traces:
        msg = "no controller traces to write into a bag"
        raise UsageError(msg)
    first = next(iter(traces.values()))
    n_runs = _runs_of(traces, runs)
    ns = stamps_ns(first.t)
    physics = any(tr.lateral_skid is not None for tr in traces.values())
    m = _Messages(typestore())
    meta = {
        "format": FORMAT,
        **metadata,
        "sample_time": float(first.t[1] - first.t[0]) if len(first.t) > 1 else None,
        "steps": first.steps,
        "samples": len(ns),
        "stamps": "simulated time t_k = k * sample_time [ns], header and receive time alike",
        "controllers": list(traces),
        "runs_in_bag": n_runs,
        "run_topics": "run 0 on /{controller}/..., run k >= 1 on /{controller}/run{k}/...",
        "last_sample": "commands, slip and twists are NaN at sample N, as in trace.csv",
        "wheel_base": float(wheel_base),
        "wheel_radius": None if wheel_radius is None else float(wheel_radius),
        "wheel_cmd": {
            "type": VECTOR3_STAMPED if wheel_radius is None else JOINT_STATE,
            "unit": "m/s" if wheel_radius is None else "rad/s",
        },
        "fixed_frame": FIXED_FRAME,
        "topics": topic_table(wheel_radius, physics),
    }
    if physics:  # only then: a kinematic plant's metadata is as it always was
        meta["physics_topics"] = {
            "lateral_skid": "m/s, Vector3Stamped x (y = z = 0)",
            "slip": "measured by the physical plant, not given",
        }
    text = json_text(meta)

    with staged_directory(Path(path), replace=replace) as stage:  # an unwritable place fails here
        metadata_msg = m.serialize(m.t[STRING](text), STRING)
        streams = [_Stream(METADATA_TOPIC, STRING, message=metadata_msg, at=0)]
        streams += _reference_streams(m, first, ns, wheel_base)
        streams.append(_tf_stream(m, traces, ns))
        for name, tr in traces.items():
            for run in range(n_runs):
                prefix = run_prefix(name, run)
                streams += _run_streams(m, tr, run, prefix, ns, wheel_base, wheel_radius)
        try:
            _write(stage, storage, m.ts, streams, ns, meta, text)
        except (OSError, sqlite3.Error) as exc:
            msg = f"cannot write the bag {path}: {getattr(exc, 'strerror', None) or exc}"
            raise OutputError(msg) from exc
    return meta
