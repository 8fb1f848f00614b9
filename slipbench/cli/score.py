"""``slipbench score``: the metrics of ``compare`` for a recorded run."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli.common import DEFAULT_CONFIG, SetOpt, echo
from slipbench.errors import UsageError
from slipbench.io import json_text

_ROLES = (
    "pose",
    "reference",
    "cmd",
    "slip",
    "slip_estimate",
    "lateral_skid",
    "joint_state",
    "imu",
    "speed",
)
#: The estimators ``--estimator`` may name: those that read the robot's sensors.
_ESTIMATORS = ("ekf", "interval")


def log_topic_map(items: list[str] | None) -> dict[str, str]:
    """``ROLE=TOPIC`` items (``--log-topic``) as a mapping; a bad item is a UsageError."""
    out: dict[str, str] = {}
    for item in items or ():
        role, sep, topic = item.partition("=")
        role, topic = role.strip().replace("-", "_"), topic.strip()
        if not sep or role not in _ROLES or not topic:
            shown = item if len(item) <= 80 else item[:77] + "..."
            msg = f"--log-topic {shown!r}: expected ROLE=TOPIC with ROLE one of {', '.join(_ROLES)}"
            raise UsageError(msg)
        if role in out:
            msg = f"--log-topic: the role {role} is given twice"
            raise UsageError(msg)
        out[role] = topic
    return out


def _topic(flag: str, what: str):
    return Annotated[str | None, typer.Option(flag, help=what, show_default=False)]


def score(
    log: Annotated[
        Path,
        typer.Argument(
            help="The log: a CSV in the trace.csv layout with at least t [s], x, y [m], theta "
            "[rad], x_ref, y_ref, theta_ref (v_r, v_l, u1, u2, v_r_cmd, v_l_cmd optional); or "
            "a ROS 2 bag (a rosbag2 directory, or a .mcap or .db3 file).",
            show_default=False,
        ),
    ],
    config: Annotated[
        Path,
        typer.Option(
            "--config",
            help="Config giving the state box, v^M, the divergence limit and the design "
            "(its artefact's ellipsoid).",
        ),
    ] = DEFAULT_CONFIG,
    label: Annotated[
        str | None, typer.Option("--label", help="Column name (default: the file's stem).")
    ] = None,
    gains: Annotated[
        Path | None, typer.Option("--gains", help="Use this artefact for the ellipsoid.")
    ] = None,
    json_out: Annotated[
        bool, typer.Option("--json", help="Print the metrics as one JSON object on stdout.")
    ] = False,
    pose_topic: _topic(
        "--pose-topic",
        "Bag: the robot's pose (Odometry, PoseStamped, PoseWithCovarianceStamped; an "
        "Odometry's twist gives wheel_tv) [default: /odom].",
    ) = None,
    reference_topic: _topic(
        "--reference-topic",
        "Bag: the reference pose (a pose type, or one stamped Path) [default: the config's "
        "trajectory over the log's times, from the origin].",
    ) = None,
    cmd_topic: _topic(
        "--cmd-topic",
        "Bag: the commands (Twist, TwistStamped, JointState in rad/s with robot.wheel_radius, "
        "Vector3Stamped x = v_r, y = v_l in m/s) [default: /cmd_vel if present, else n/a].",
    ) = None,
    slip_topic: _topic(
        "--slip-topic", "Bag: the true slips (Vector3Stamped x right, y left)."
    ) = None,
    slip_estimate_topic: _topic(
        "--slip-estimate-topic", "Bag: the slip estimates (Vector3Stamped x right, y left)."
    ) = None,
    lateral_skid_topic: _topic(
        "--lateral-skid-topic",
        "Bag: a physical plant's sideways skid speed (Vector3Stamped x [m/s], sim --bag's "
        "/<controller>/lateral_skid): adds slip_outside_range_fraction (with --slip-topic, "
        "against design.slip) and lateral_skid_max.",
    ) = None,
    joint_state_topic: _topic(
        "--joint-state-topic",
        "Bag: raw wheel speeds (JointState velocity [rad/s] of the joints [right, left], the "
        "first two, x robot.wheel_radius): with --imu-topic and/or --speed-topic, the slip "
        "estimator (simulation.estimator, or --estimator) runs on them and its estimate and "
        "bound are scored against --slip-topic.",
    ) = None,
    imu_topic: _topic(
        "--imu-topic", "Bag: the yaw rate for the estimator (Imu angular_velocity.z [rad/s])."
    ) = None,
    speed_topic: _topic(
        "--speed-topic",
        "Bag: the forward ground speed for the estimator (Odometry or TwistStamped "
        "twist.linear.x [m/s], from odometry or GNSS).",
    ) = None,
    estimator: Annotated[
        str | None,
        typer.Option(
            "--estimator",
            help="ekf or interval: the estimator run on the raw sensor topics [default: the "
            "config's simulation.estimator].",
            show_default=False,
        ),
    ] = None,
    set_: SetOpt = None,
) -> None:
    """Score a recorded run with the metrics of compare (errors in m and rad).

    The true error is recomputed from the logged poses by (6); metrics whose columns are
    missing, or that a log cannot tell (slip_clip_fraction, step_time_us), are n/a, never 0.
    A bag's topics are put on the pose topic's times (a reference interpolated, commands and
    slips held). With raw sensor topics (--joint-state-topic and --imu-topic and/or
    --speed-topic) the slip estimator runs on them, causally on the config's sample time, and
    its estimate and bound are scored (against --slip-topic where the bag has the truth).
    """
    sensors = (joint_state_topic, imu_topic, speed_topic)
    if estimator is not None:
        if estimator not in _ESTIMATORS:
            msg = f"--estimator: expected one of {', '.join(_ESTIMATORS)}, found {estimator!r}"
            raise UsageError(msg)
        if all(t is None for t in sensors):
            msg = "--estimator runs on raw sensor topics: give --joint-state-topic with them"
            raise UsageError(msg)
        set_ = [*(set_ or []), f"simulation.estimator={estimator}"]
    cfg = api.load_config(config, set_)
    topics = {
        "pose": pose_topic,
        "reference": reference_topic,
        "cmd": cmd_topic,
        "slip": slip_topic,
        "slip_estimate": slip_estimate_topic,
        "lateral_skid": lateral_skid_topic,
        "joint_state": joint_state_topic,
        "imu": imu_topic,
        "speed": speed_topic,
    }
    result = api.score(log, cfg, gains, label=label, topics=topics)  # a bad log: before a solve
    for warning in result.warnings:
        typer.echo(f"slipbench: warning: {warning}", err=True)
    if json_out:
        typer.echo(json_text(result.to_json()))
        return
    if result.note:
        echo(result.note)
    echo(result.table().rstrip())
    echo()
    echo(f"not available from this log: {', '.join(result.missing) or 'none'}")
