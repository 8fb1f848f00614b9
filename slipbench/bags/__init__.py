"""ROS 2 bags (rosbag2, MCAP or SQLite 3), read and written with rosbags (no ROS installation).

:mod:`~slipbench.bags.layout` holds what both directions share (message types, storage files,
topics, CDR facts); :mod:`~slipbench.bags.read` reads a bag as a recorded reference or a log,
:mod:`~slipbench.bags.write` writes simulated runs.  Where it sits: the reader builds
:class:`slipbench.closedloop.recorded.Table` objects (checked by that module's bounds; wheel
speeds by :mod:`slipbench.design.model`) and the writer takes
:class:`slipbench.closedloop.traces.Traces`, so ``bags`` stands above ``closedloop`` and
``design`` (and ``io``, ``errors``), beside ``export`` and ``report``, below ``experiments``.
One import runs back up to it: the ``rosbag`` trajectory kind of
:mod:`slipbench.closedloop.trajectories` calls the reader, lazily, when it is sampled.
"""

from slipbench.bags.layout import topic_table
from slipbench.bags.read import (
    Bag,
    LogTopics,
    is_bag,
    log_table,
    open_bag,
    reference_notes,
    reference_span,
    reference_table,
)
from slipbench.bags.write import bag_target, check_wheel_radius, write_bag

__all__ = [
    "Bag",
    "LogTopics",
    "bag_target",
    "check_wheel_radius",
    "is_bag",
    "log_table",
    "open_bag",
    "reference_notes",
    "reference_span",
    "reference_table",
    "topic_table",
    "write_bag",
]
