"""A physical plant's bag (``simulation.plant: traction | mujoco``): its measured slip and
sideways skid as topics, read back by ``score``; and a kinematic plant's bag byte for byte as it
was before those topics existed."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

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
    h.update((Path(bag) / "metadata.yaml").read_bytes().split(b"custom_data:")[-1])
    return h.hexdigest()
