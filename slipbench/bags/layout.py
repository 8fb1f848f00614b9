"""The layout of a ROS 2 bag as slipbench reads and writes it, written once for both directions.

The message types, the rosbag2 storage files and metadata, the topics a written bag holds
(:func:`topic_table`), the type definitions (ROS 2 Humble's: :func:`typestore`) and the CDR
facts both codecs rely on: a message is a 4-byte encapsulation header (:data:`CDR_HEADER`,
its second byte 1 for little-endian) and then its fields, each aligned to its own size counted
from the end of that header; a ``builtin_interfaces/msg/Time`` is ``int32 sec, uint32 nanosec``
(:data:`STAMP`); a string is its ``uint32`` length (the NUL included) and its bytes; a
``geometry_msgs/msg/Pose`` is 7 float64 (position x, y, z, orientation x, y, z, w) aligned to
8 (:data:`POSE_DOUBLES`).  Nothing here reads or writes a file.
"""

from __future__ import annotations

from functools import lru_cache

__all__ = [
    "BAG_VERSION",
    "CDR_HEADER",
    "CUSTOM_DATA",
    "FIXED_FRAME",
    "FORMAT",
    "IMU",
    "JOINT_STATE",
    "METADATA_FILE",
    "METADATA_TOPIC",
    "NS_PER_S",
    "ODOMETRY",
    "PATH",
    "PHYSICS_RUN_TOPICS",
    "POSE_COV",
    "POSE_DOUBLES",
    "POSE_STAMPED",
    "REFERENCE_ODOM",
    "REFERENCE_PATH",
    "RUN_TOPICS",
    "STAMP",
    "STORAGES",
    "STRING",
    "SUFFIXES",
    "TF_MESSAGE",
    "TF_TOPIC",
    "TWIST",
    "TWIST_STAMPED",
    "VECTOR3_STAMPED",
    "WHEEL_JOINTS",
    "run_prefix",
    "stamp_ns",
    "topic_table",
    "typestore",
]

# -- message types ---------------------------------------------------------------------------

ODOMETRY = "nav_msgs/msg/Odometry"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV = "geometry_msgs/msg/PoseWithCovarianceStamped"
PATH = "nav_msgs/msg/Path"
JOINT_STATE = "sensor_msgs/msg/JointState"
IMU = "sensor_msgs/msg/Imu"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"

# -- the rosbag2 files -----------------------------------------------------------------------

#: Storage plugins of ``--bag-storage`` and the file suffix each writes.
STORAGES = {"mcap": ".mcap", "sqlite3": ".db3"}
#: A file read as a bag by its suffix.
SUFFIXES = tuple(STORAGES.values())
#: The file that makes a directory a rosbag2.
METADATA_FILE = "metadata.yaml"
#: The rosbag2 metadata version written (``metadata.yaml``; 8 is Jazzy's, with custom_data).
BAG_VERSION = 8
#: The ``custom_data`` keys of ``metadata.yaml`` (beside ``slipbench.metadata``, the whole JSON)
#: and the metadata entry each holds.
CUSTOM_DATA = {
    "config": "slipbench.config",
    "seed": "slipbench.seed",
    "config_sha256": "slipbench.config_sha256",
    "slipbench_version": "slipbench.version",
}
#: What ``/metadata`` calls its own layout.
FORMAT = "slipbench.bag/1"

# -- the topics of a written bag -------------------------------------------------------------

#: The fixed frame of every pose; each robot's body frame is ``<controller>/base_link``.
FIXED_FRAME = "odom"
#: Joint names of ``wheel_cmd`` when it is a ``sensor_msgs/msg/JointState``.
WHEEL_JOINTS = ("right_wheel", "left_wheel")
#: The topics of one run of one controller, under :func:`run_prefix`.
RUN_TOPICS = ("odom", "wheel_cmd", "slip_estimate", "slip", "error")
#: The topics a physical plant's run (``simulation.plant: traction | mujoco``) has after
#: :data:`RUN_TOPICS`, under the same prefix; a kinematic plant's bag has none of them.
PHYSICS_RUN_TOPICS = ("lateral_skid",)
#: The topics of the reference, of the transforms and of the provenance.
REFERENCE_ODOM, REFERENCE_PATH = "/reference/odom", "/reference/path"
TF_TOPIC, METADATA_TOPIC = "/tf", "/metadata"


def run_prefix(controller: str, run: int) -> str:
    """The topic prefix of run ``run`` of ``controller``: ``/<controller>`` for run 0,
    ``/<controller>/run<k>`` for run k >= 1."""
    return f"/{controller}" if run == 0 else f"/{controller}/run{run}"


def topic_table(wheel_radius: float | None = None, physics: bool = False) -> list[dict[str, str]]:
    """The topics of a bag as rows ``topic``, ``type``, ``content`` (``{controller}`` stands
    for each controller; a run ``k >= 1`` has the same five topics under
    ``/{controller}/run{k}/``, six with ``physics``).

    ``physics``: the bag of a physical plant (``simulation.plant: traction | mujoco``), whose
    ``slip`` is the measured slip and which has the ``lateral_skid`` topic
    (:data:`PHYSICS_RUN_TOPICS`); without it the table is the kinematic plant's, as it always
    was."""
    if wheel_radius is None:
        cmd = (VECTOR3_STAMPED, "commanded wheel rim speeds x = v_r_cmd, y = v_l_cmd [m/s], z = 0")
    else:
        cmd = (
            JOINT_STATE,
            f"commanded wheel speeds, velocity [rad/s] of joints {', '.join(WHEEL_JOINTS)} "
            f"(rim speed / robot.wheel_radius {wheel_radius:g} m)",
        )
    slip = "true slip x = i_r, y = i_l [-]"
    physical = []
    if physics:
        slip = (
            "true slip x = i_r, y = i_l [-], measured by the physical plant: each wheel's "
            "contact longitudinal ground speed over its rim speed, over the sample"
        )
        physical = [
            (
                "/{controller}/lateral_skid",
                VECTOR3_STAMPED,
                "the physical plant's sideways skid speed x = |v_y| [m/s] of the axle's centre "
                "along the body's y axis, mean over the sample (y = z = 0)",
            )
        ]
    rows = [
        (
            "/{controller}/odom",
            ODOMETRY,
            "true pose x, y [m] (z = 0), heading as the quaternion (0, 0, sin(theta/2), "
            "cos(theta/2)); twist linear.x = (v_r + v_l)/2 [m/s], angular.z = (v_r - v_l)/b "
            "[rad/s] of the applied wheel speeds (trace.csv's v_r, v_l); frame odom, child "
            "{controller}/base_link",
        ),
        ("/{controller}/wheel_cmd", *cmd),
        ("/{controller}/slip_estimate", VECTOR3_STAMPED, "x = i_r_est, y = i_l_est [-]"),
        ("/{controller}/slip", VECTOR3_STAMPED, slip),
        (
            "/{controller}/error",
            VECTOR3_STAMPED,
            "true tracking error (6) x = e_x, y = e_y [m], z = e_theta [rad], robot frame",
        ),
        *physical,
        (
            REFERENCE_ODOM,
            ODOMETRY,
            "reference pose; twist of the reference wheel speeds v_r_ref, v_l_ref",
        ),
        (REFERENCE_PATH, PATH, "one message: the reference pose of every sample, stamped"),
        (
            TF_TOPIC,
            TF_MESSAGE,
            "run 0: odom -> {controller}/base_link per controller, odom -> reference/base_link",
        ),
        (METADATA_TOPIC, STRING, "one message: provenance and this table as JSON"),
    ]
    return [{"topic": t, "type": ty, "content": c} for t, ty, c in rows]


# -- time and CDR ----------------------------------------------------------------------------

NS_PER_S = 1_000_000_000
#: The encapsulation header of a CDR message [bytes]; fields are aligned from its end.
CDR_HEADER = 4
#: The struct format of a ``builtin_interfaces/msg/Time`` (int32 sec, uint32 nanosec: 8 bytes,
#: aligned to 4), without its byte order.
STAMP = "iI"
#: The float64 of a ``geometry_msgs/msg/Pose`` (position x, y, z; orientation x, y, z, w).
POSE_DOUBLES = 7


def stamp_ns(sec, nanosec):
    """A stamp's ``sec`` and ``nanosec`` (ints or integer arrays) as nanoseconds."""
    return sec * NS_PER_S + nanosec


@lru_cache(maxsize=1)
def typestore():
    """The ROS 2 Humble type definitions (rosbags' typestore, made once): what a bag is
    written with, and what decodes a bag that carries no definitions of its own (an SQLite bag
    of Humble; they are the Jazzy ones for every type read)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)
