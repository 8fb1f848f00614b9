"""A physical plant's bag (``simulation.plant: traction | mujoco``): its measured slip and
sideways skid as topics, read back by ``score``; and a kinematic plant's bag byte for byte as it
was before those topics existed."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
import yaml
from numpy.testing import assert_array_equal

from slipbench.bags import write_bag
from slipbench.closedloop.traces import Traces


def synthetic_traces(offset: float = 0.0, steps: int = 12, runs: int = 2, physics: bool = False):
    """Traces of exact binary fractions (no libm: the same bytes on every machine)."""
    N, n = steps, runs
    k = np.arange(N + 1, dtype=float)[:, None, None] / 64.0 + offset
    r = np.arange(n, dtype=float)[None, :, None] / 8.0

    def per(shape_n, width, scale):
        a = (k[:shape_n] + r) * scale + np.arange(width)[None, None, :] / 16.0
        return np.ascontiguousarray(a)

    pose = per(N + 1, 3, 1.0)
    slip = per(N, 2, 0.25)
    extra = {}
    if physics:
        extra = {
            "lateral_skid": np.ascontiguousarray(per(N, 1, 0.5)[..., 0]),
            "slip_outside": np.zeros(n, dtype=np.int64),
        }
    return Traces(
        t=np.arange(N + 1) / 8.0,
        pose=pose,
        ref_pose=pose[:, 0] + 1.0 / 32.0,
        e_true=per(N + 1, 3, 0.5),
        e_meas=per(N, 3, 0.5),
        ref_wheels=np.full((N, 2), 0.75),
        slip=slip,
        slip_est=slip + 1.0 / 128.0,
        u=per(N, 2, 2.0),
        cmd=per(N, 2, 1.5),
        wheels=per(N, 2, 1.25),
        slip_clipped=np.zeros(n, dtype=np.int64),
        diverged_at=np.full(n, N + 1),
        controller_s=0.0,
        controller="synthetic",
        seed=0,
        **extra,
    )


def message_digest(bag) -> str:
    """sha256 of every message of a bag (topic, type, receive time, CDR bytes, in the order
    written) and of its ``custom_data``: the bag's content, whatever the storage's framing and
    compression."""
    from rosbags.rosbag2 import Reader

    h = hashlib.sha256()
    with Reader(bag) as r:
        for conn, ns, raw in r.messages():
            h.update(f"{conn.topic}\0{conn.msgtype}\0{ns}\0".encode())
            h.update(bytes(raw))
    info = yaml.safe_load((Path(bag) / "metadata.yaml").read_text())
    for key, value in sorted(info["rosbag2_bagfile_information"]["custom_data"].items()):
        h.update(f"{key}\0{value}\0".encode())
    return h.hexdigest()


#: :func:`message_digest` of the bags of :func:`_kinematic_bag`, written by the code before the
#: physics topics existed (bf9eda2): a kinematic plant's bag must stay as it was.
BEFORE = {
    ("mcap", None): "c5d8eb04879dba92418b7445f7aedeae7a42a44db5caa43ea340f36649a76f51",
    ("mcap", 0.1): "c69ef691cff62a4b9d6d0e094cea776521343ad60f46aeac7c7d581cad9095c7",
    ("sqlite3", None): "c5d8eb04879dba92418b7445f7aedeae7a42a44db5caa43ea340f36649a76f51",
    ("sqlite3", 0.1): "c69ef691cff62a4b9d6d0e094cea776521343ad60f46aeac7c7d581cad9095c7",
}


def _write(path, physics: bool, storage: str = "mcap", radius=None):
    traces = {
        "a": synthetic_traces(physics=physics),
        "b": synthetic_traces(0.5, physics=physics),
    }
    return write_bag(
        path, traces, wheel_base=0.5, metadata={"seed": 1}, storage=storage, wheel_radius=radius
    )


@pytest.mark.parametrize(("storage", "radius"), list(BEFORE))
def test_a_kinematic_plants_bag_is_as_it_was_before_the_physics_topics(tmp_path, storage, radius):
    meta = _write(tmp_path / "k", physics=False, storage=storage, radius=radius)
    assert message_digest(tmp_path / "k") == BEFORE[(storage, radius)]
    assert "physics_topics" not in meta
    assert not any("lateral_skid" in row["topic"] for row in meta["topics"])


def _messages(bag) -> dict[str, list]:
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([Path(bag)]) as r:
        for conn, ns, raw in r.messages():
            out.setdefault(conn.topic, []).append((ns, r.deserialize(raw, conn.msgtype)))
    return out


def test_a_physical_plants_bag_has_its_measured_slip_and_skid_per_run(tmp_path):
    meta = _write(tmp_path / "p", physics=True)
    messages = _messages(tmp_path / "p")
    tr = synthetic_traces(physics=True)
    ns = np.rint(tr.t * 1e9).astype(np.int64)
    for run, prefix in enumerate(("/a", "/a/run1")):
        skid = messages[f"{prefix}/lateral_skid"]
        assert [t for t, _ in skid] == ns.tolist()
        got = np.array([[m.vector.x, m.vector.y, m.vector.z] for _, m in skid])
        assert_array_equal(got[:-1, 0], tr.lateral_skid[:, run])
        assert np.isnan(got[-1, 0])  # sample N has no step, as trace.csv's last row
        assert (got[:, 1:] == 0).all()
        assert {m.header.frame_id for _, m in skid} == {f"{prefix[1:]}/base_link"}
        slip = np.array([[m.vector.x, m.vector.y] for _, m in messages[f"{prefix}/slip"]])
        assert_array_equal(slip[:-1], tr.slip[:, run])
    rows = {row["topic"]: row for row in meta["topics"]}
    assert rows["/{controller}/lateral_skid"]["type"] == "geometry_msgs/msg/Vector3Stamped"
    assert "measured" in rows["/{controller}/slip"]["content"]
    assert set(meta["physics_topics"]) == {"lateral_skid", "slip"}
    # the physics topics come after the five of every run; the kinematic ones are unchanged
    _write(tmp_path / "k", physics=False)
    kinematic = _messages(tmp_path / "k")
    assert set(messages) - set(kinematic) == {
        f"{p}/lateral_skid" for p in ("/a", "/a/run1", "/b", "/b/run1")
    }
