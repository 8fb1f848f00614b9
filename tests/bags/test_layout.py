"""The layout both directions share: its CDR facts against rosbags' own serializer, and the
topics a written bag holds against the types the reader takes for each role."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from slipbench.bags import layout as L
from slipbench.bags import read


@pytest.mark.parametrize("little_endian", [True, False])
@pytest.mark.parametrize("frame", ["", "odom", "a/b/base_link"])
def test_the_cdr_facts_are_those_of_rosbags_serializer(little_endian, frame):
    ts = L.typestore()
    g = ts.types
    values = (1.5, -2.25, 0.0, 0.1, 0.2, 0.3, 0.9)
    pose = g["geometry_msgs/msg/Pose"](
        g["geometry_msgs/msg/Point"](*values[:3]), g["geometry_msgs/msg/Quaternion"](*values[3:])
    )
    header = g["std_msgs/msg/Header"](g["builtin_interfaces/msg/Time"](-7, 999_999_999), frame)
    msg = g[L.POSE_STAMPED](header, pose)
    raw = bytes(ts.serialize_cdr(msg, L.POSE_STAMPED, little_endian=little_endian))
    order = "<" if little_endian else ">"
    assert raw[1] == (1 if little_endian else 0)
    at = L.CDR_HEADER
    assert struct.unpack_from(order + L.STAMP, raw, at) == (-7, 999_999_999)
    at += struct.calcsize("<" + L.STAMP)
    (length,) = struct.unpack_from(order + "I", raw, at)
    assert length == len(frame) + 1  # the NUL counted
    at += 4 + length
    at += -(at - L.CDR_HEADER) % 8
    got = struct.unpack_from(f"{order}{L.POSE_DOUBLES}d", raw, at)
    assert_array_equal(got, values)
    assert at + 8 * L.POSE_DOUBLES == len(raw)
    assert L.stamp_ns(-7, 999_999_999) == -6_000_000_001
    assert_array_equal(L.stamp_ns(np.array([1, 2]), np.array([3, 4])), [1e9 + 3, 2e9 + 4])


@pytest.mark.parametrize("wheel_radius", [None, 0.05])
def test_every_topic_written_is_a_type_the_reader_takes_for_its_role(wheel_radius):
    types = {row["topic"]: row["type"] for row in L.topic_table(wheel_radius)}
    controller = {name: types[f"/{{controller}}/{name}"] for name in L.RUN_TOPICS}
    assert len(controller) == len(L.RUN_TOPICS)
    assert controller["odom"] in read.LOG_ROLES["pose"]
    assert controller["wheel_cmd"] in read.LOG_ROLES["cmd"]
    assert controller["slip"] in read.LOG_ROLES["slip"]
    assert controller["slip_estimate"] in read.LOG_ROLES["slip_estimate"]
    for topic in (L.REFERENCE_ODOM, L.REFERENCE_PATH):
        assert types[topic] in read.LOG_ROLES["reference"]
        assert types[topic] in read.REFERENCE_TYPES
    assert {L.TF_TOPIC, L.METADATA_TOPIC} <= set(types)
    assert tuple(L.STORAGES.values()) == L.SUFFIXES
    assert L.run_prefix("adaptive", 0) == "/adaptive"
    assert L.run_prefix("adaptive", 3) == "/adaptive/run3"


def test_a_physical_plants_topics_are_the_kinematic_ones_and_its_skid():
    kinematic = L.topic_table(0.05)
    physical = L.topic_table(0.05, physics=True)
    assert [r["topic"] for r in physical] == [
        *[r["topic"] for r in kinematic[:5]],
        "/{controller}/lateral_skid",
        *[r["topic"] for r in kinematic[5:]],
    ]
    skid = {r["topic"]: r["type"] for r in physical}["/{controller}/lateral_skid"]
    assert skid in read.LOG_ROLES["lateral_skid"]
    assert L.PHYSICS_RUN_TOPICS == ("lateral_skid",)
    # the sensor roles read the types a robot publishes them as
    assert read.SENSOR_ROLES["imu"] == (L.IMU,)
    assert read.SENSOR_ROLES["joint_state"] == (L.JOINT_STATE,)
    assert set(read.SENSOR_ROLES["speed"]) == {L.ODOMETRY, L.TWIST_STAMPED}
