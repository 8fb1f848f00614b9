"""``sim``, ``compare`` and ``margins`` on the MuJoCo plant (configs/mujoco.yaml): the files say
which plant ran and carry its metrics and trace column; every controller runs on it.

Skipped without MuJoCo (``pip install 'slipbench[physics]'``; ``make test-slow`` installs it).
"""

from __future__ import annotations

import csv
import json

import pytest

from slipbench.closedloop.metrics import METRICS, PHYSICS_METRICS
from slipbench.closedloop.traces import PHYSICS_TRACE_COLUMNS, TRACE_COLUMNS

from ..conftest import run_cli

pytest.importorskip("mujoco")

SHORT = ["--set", "trajectory.duration=3"]


def test_sim_on_mujoco_writes_the_lateral_skid_and_says_the_plant(workdir, capsys):
    rc, out, err = run_cli(
        capsys, "sim", "configs/mujoco.yaml", "--controller", "canudas", "--out", "s", *SHORT
    )
    assert rc == 0, err
    with open(workdir / "s" / "trace.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == TRACE_COLUMNS + PHYSICS_TRACE_COLUMNS
    assert len(rows) == 31
    skid = [float(r["lateral_skid"]) for r in rows[:-1]]
    assert all(0.0 <= v < 0.05 for v in skid)
    # the slip column is the measured slip: near 0 on a dry floor, not simulation.slip's sweep
    assert all(abs(float(r["i_r"])) < 0.05 for r in rows[:-1])
    md = (workdir / "s" / "metrics.md").read_text()
    assert "plant: mujoco (mu 1, c_rr 0, no patches; generated robot" in md
    assert "plant: mujoco" in out
    assert "lateral_skid_max [m/s]" in md
    html = (workdir / "s" / "report.html").read_text()
    assert "plant: mujoco (mu 1" in html
    body = json.loads((workdir / "s" / "metrics.json").read_text())
    assert body["engine"] == {"canudas": "mujoco"}
    assert body["plant"]["kind"] == "mujoco"
    assert body["plant"]["mujoco_version"] == "4.2.0"
    assert set(PHYSICS_METRICS) <= set(body["units"])


@pytest.mark.slow
def test_a_mujoco_bag_carries_its_skid_and_scores_the_physics_metrics_as_sim_did(workdir, capsys):
    argv = ["sim", "configs/mujoco.yaml", "--controller", "canudas", "--out", "s", *SHORT]
    rc, _, err = run_cli(capsys, *argv, "--bag", "s/run.mcap")
    assert rc == 0, err
    with open(workdir / "s" / "metrics.csv", newline="") as f:
        want = {r["metric"]: float(r["mean"]) for r in csv.DictReader(f)}
    topics = ["--pose-topic", "/canudas/odom", "--slip-topic", "/canudas/slip"]
    topics += ["--lateral-skid-topic", "/canudas/lateral_skid"]
    rc, out, err = run_cli(
        capsys, "score", "s/run", *topics, "--config", "configs/mujoco.yaml", *SHORT, "--json"
    )
    assert rc == 0, err
    got = json.loads(out)["metrics"]
    assert want["lateral_skid_max"] > 0  # MuJoCo's contact skids a little even on a dry floor
    for metric in PHYSICS_METRICS:
        assert got[metric] == pytest.approx(want[metric], rel=1e-9, abs=1e-12), metric


@pytest.mark.slow
def test_compare_and_margins_run_every_controller_on_mujoco(workdir, capsys):
    """Every controller of configs/mujoco.yaml (the eight of the registry) on the plant, in
    compare and margins, with the plant's metrics in every table."""
    args = ["--set", "trajectory.duration=10"]
    rc, _, err = run_cli(
        capsys, "compare", "configs/mujoco.yaml", "--runs", "2", "--out", "c", "--no-plots", *args
    )
    assert rc == 0, err
    body = json.loads((workdir / "c" / "metrics.json").read_text())
    assert len(body["controllers"]) == 8
    assert set(body["engine"].values()) == {"mujoco"}
    for name, table in body["controllers"].items():
        assert set(table) == set(METRICS) | set(PHYSICS_METRICS), name
        assert table["diverged_fraction"]["mean"] == 0.0, name
    with open(workdir / "c" / "per_run.csv") as f:
        assert next(csv.reader(f))[-2:] == list(PHYSICS_METRICS)
    rc, _out, err = run_cli(
        capsys,
        "margins",
        "configs/mujoco.yaml",
        "--controllers",
        ",".join(body["controllers"]),
        "--axes",
        "delay",
        "--runs",
        "1",
        "--out",
        "m",
        "--no-plots",
        *args,
    )
    assert rc == 0, err
    md = (workdir / "m" / "margins.md").read_text()
    assert "plant: mujoco" in md
    margins = json.loads((workdir / "m" / "margins.json").read_text())["margins"]
    assert len(margins) == 8
