"""ROS 2 parameters of a certified law: ``<prefix>_params.yaml``, a node's ``ros__parameters``."""

from __future__ import annotations

from pathlib import Path

from slipbench.export.lawdata import LawData
from slipbench.io import write_text

__all__ = ["write_ros2"]


def _list(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def write_ros2(data: LawData, out: Path, *, prefix: str, node: str) -> list[Path]:
    """Write ``<prefix>_params.yaml`` (``<node>: ros__parameters: ...``)."""
    p = data.provenance
    cert = p["certificate"]
    text = f"""# slipbench certified law as ROS 2 parameters (load with --params-file).
# Config {p["config_name"]!r}, config_sha256 {p["config_sha256"]}, data_sha256 {p["data_sha256"]},
# mu = {p["mu"]:.9g}, certificate passed (vertex residual {cert["lyapunov_vertex_max_eig"]:.3g},
# input margin {cert["input_margin_min"]:.4g} m/s), solver {p["solver"]} ({p["status"]}),
# slipbench {p["slipbench_version"]}, created {p["created_utc"]}.
# Names and units:
#   sample_time [s]; wheel_base b [m]; max_wheel_speed v^M [m/s];
#   wheel_speed_ref_bounds [lo, hi] of both reference wheel speeds [m/s];
#   slip_bounds [lo, hi] of both slips [-];
#   vertices: the 16 vertices of Gamma, (16, 4) row-major, columns v_r_ref, v_l_ref, i_r, i_l;
#   gains: the vertex gains K_j, (16, 2, 3) row-major (K_j[r][c] at 6*j + 3*r + c), u = K e
#   with e = (e_x [m], e_y [m], e_theta [rad]) in the robot frame and u = (u_1 [m/s], u_2 [rad/s]).
# The law: see the README's "Deploying the law" (the same as the C export and gains.law()).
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
    mu: {p["mu"]!r}
    slipbench_version: "{p["slipbench_version"]}"
"""
    return [write_text(Path(out) / f"{prefix}_params.yaml", text)]
