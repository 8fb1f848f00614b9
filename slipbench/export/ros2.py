"""ROS 2 parameters of a certified law, ``<prefix>_params.yaml``, a node's ``ros__parameters``,
and of the slip estimator beside it, ``<prefix>_estimator_params.yaml``."""

from __future__ import annotations

import math
import re
from pathlib import Path

from slipbench.errors import UsageError
from slipbench.export.estimatordata import PARAMETER_UNITS, SENSOR_UNITS, EstimatorData
from slipbench.export.lawdata import LawData, slip_error_lines
from slipbench.io import write_text

__all__ = ["NODE_NAME_MAX", "check_node", "write_estimator_ros2", "write_ros2"]

#: The longest node name ROS 2 accepts (``RMW_NODE_NAME_MAX_NAME_LENGTH``).
NODE_NAME_MAX = 255
_NODE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def check_node(node: str) -> str:
    """``node`` if it is a valid ROS 2 node name (rcl's rules: not empty, only ASCII letters,
    digits and underscores, not starting with a digit, at most :data:`NODE_NAME_MAX`
    characters); it becomes a YAML key of the parameters file, so nothing else may pass.

    Raises
    ------
    UsageError
        Naming the rule the name breaks.
    """
    shown = repr(node) if len(node) <= 60 else repr(node[:60]) + "..."
    if not node:
        why = "is empty"
    elif len(node) > NODE_NAME_MAX:
        why = f"is longer than {NODE_NAME_MAX} characters"
    elif node[0].isdigit():
        why = "starts with a digit"
    elif not _NODE_NAME.fullmatch(node):
        why = "may hold only ASCII letters, digits and underscores"
    else:
        return node
    msg = f"--node {shown}: a ROS 2 node name {why} (e.g. slipbench_controller)"
    raise UsageError(msg)


def _list(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def write_ros2(data: LawData, out: Path, *, prefix: str, node: str) -> list[Path]:
    """Write ``<prefix>_params.yaml`` (``<node>: ros__parameters: ...``); ``node`` checked by
    :func:`check_node`."""
    check_node(node)
    p = data.provenance
    cert = p["certificate"]
    slip = "\n".join(f"# {line}" for line in slip_error_lines(p))
    tolerated = (
        ""
        if p.get("slip_error") is None
        else (f"\n    slip_error_tolerated: {p['slip_error']['slip_error_tolerated']!r}")
    )
    text = f"""# slipbench certified law as ROS 2 parameters (load with --params-file).
# Config {p["config_name"]!r}, config_sha256 {p["config_sha256"]}, data_sha256 {p["data_sha256"]},
# mu = {p["mu"]:.9g}, certificate passed (vertex residual {cert["lyapunov_vertex_max_eig"]:.3g},
# input margin {cert["input_margin_min"]:.4g} m/s), solver {p["solver"]} ({p["status"]}),
# slipbench {p["slipbench_version"]}, created {p["created_utc"]}.
{slip}
# Names and units:
#   sample_time [s]; wheel_base b [m]; max_wheel_speed v^M [m/s];
#   wheel_speed_ref_bounds [lo, hi] of both reference wheel speeds [m/s];
#   slip_bounds [lo, hi] of both slips [-];
#   vertices: the 16 vertices of Gamma, (16, 4) row-major, columns v_r_ref, v_l_ref, i_r, i_l;
#   gains: the vertex gains K_j, (16, 2, 3) row-major (K_j[r][c] at 6*j + 3*r + c), u = K e
#   with e = (e_x [m], e_y [m], e_theta [rad]) in the robot frame and u = (u_1 [m/s], u_2 [rad/s]);
#   slip_error_tolerated (when the artefact stores it): delta* [-] of the slip-estimate error above.
# The law: see docs/guide/export.md (the same as the C export and gains.law()).
{node}:
  ros__parameters:
    sample_time: {data.sample_time!r}
    wheel_base: {data.wheel_base!r}
    max_wheel_speed: {data.max_wheel_speed!r}
    wheel_speed_ref_bounds: {_list(data.v_ref_bounds)}
    slip_bounds: {_list(data.slip_bounds)}
    vertices: {_list(data.vertices.ravel())}
    gains: {_list(data.gains.ravel())}
    config_sha256: "{p["config_sha256"]}"
    data_sha256: "{p["data_sha256"]}"
    mu: {p["mu"]!r}{tolerated}
    slipbench_version: "{p["slipbench_version"]}"
"""
    return [write_text(Path(out) / f"{prefix}_params.yaml", text)]


def _yaml_number(x) -> str:
    """A YAML 1.1 number (ROS 2's parser and PyYAML read it as one): an int as it is, a float
    with a dot before any exponent (``1e-12`` is a string in YAML 1.1, ``1.0e-12`` a float)."""
    if isinstance(x, bool | str):
        msg = f"not a number: {x!r}"
        raise TypeError(msg)
    if isinstance(x, int):
        return str(x)
    text = repr(float(x))
    mantissa, _, exponent = text.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    if exponent and exponent[0] not in "+-":
        exponent = "+" + exponent
    return mantissa + (f"e{exponent}" if exponent else "")


def _yaml_fields(obj, units: dict, indent: str) -> list[str]:
    """``name: value  # [unit]`` lines of a dataclass's numeric fields (pairs as lists); an
    unbounded (infinite) value is left out, with a comment."""
    lines = []
    for name, value in vars(obj).items():
        unit = units[name].split(";")[0]
        if isinstance(value, tuple):
            text = f"[{', '.join(_yaml_number(v) for v in value)}]"
        elif isinstance(value, float) and not math.isfinite(value):
            lines.append(f"{indent}# {name}: absent, unbounded [{unit}]")
            continue
        else:
            text = _yaml_number(value)
        lines.append(f"{indent}{name}: {text}  # [{unit}]")
    return lines


def write_estimator_ros2(
    estimator: EstimatorData, law: LawData, out: Path, *, prefix: str, node: str
) -> list[Path]:
    """Write ``<prefix>_estimator_params.yaml``: the estimator's parameters and sensors under
    ``<node>: ros__parameters: estimator:`` (parameter names ``estimator.<field>`` and
    ``estimator.sensors.<sensor>.<field>``), beside the law's ``<prefix>_params.yaml``."""
    check_node(node)
    p = law.provenance
    s = estimator.sensors
    body = [f'      name: "{estimator.name}"']
    body += _yaml_fields(estimator.params, PARAMETER_UNITS, "      ")
    body.append("      sensors:")
    body.append(f"        sample_time: {_yaml_number(s.sample_time)}  # [s]")
    for name in ("encoders", "gyro", "speed_source"):
        body.append(f"        {name}:")
        body += _yaml_fields(getattr(s, name), SENSOR_UNITS[name], "          ")
    lines = "\n".join(body)
    text = f"""# slipbench slip estimator {estimator.name!r} as ROS 2 parameters, beside the law's
# {prefix}_params.yaml: load both (--params-file {prefix}_params.yaml --params-file
# {prefix}_estimator_params.yaml).  Config {p["config_name"]!r}, config_sha256
# {p["config_sha256"]},
# slipbench {p["slipbench_version"]}, created {p["created_utc"]}.
# The estimator is slipbench.closedloop.estimators.{estimator.name} (docs/guide/estimators.md),
# the same as the C export's {prefix}_estimator.c; units in brackets.  (The simulator's
# oracle reads the true slip: it has nothing to run on a robot and is never exported.)
{node}:
  ros__parameters:
    estimator:
{lines}
"""
    return [write_text(Path(out) / f"{prefix}_estimator_params.yaml", text)]
