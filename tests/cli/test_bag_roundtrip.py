"""The round trip of issue 22: a bag written by ``sim --bag`` is read back as a log (``score``)
and as a reference (``trajectory.kind: rosbag``), and gives the numbers of the CSV path (on the
lap config: a recorded path whose smoothed reference stays inside the design box).

Independent reasons for the expected values: the per-run metrics ``sim`` writes to
``metrics.csv`` come from the simulator's own sums, not from any reader; the reference read from
the bag is compared with the one read from the ``t,x,y`` CSV made of ``trace.csv``'s reference
columns (another file format, another reader).
"""

from __future__ import annotations

import csv
import json

import pytest
import yaml

from slipbench.closedloop.metrics import METRICS

from ..conftest import run_cli


def _metrics(path):
    with open(path, newline="") as f:
        return {r["metric"]: float(r["mean"]) for r in csv.DictReader(f)}


def _sim(capsys, *extra):
    args = ["sim", "--controller", "adaptive", "--out", "out/one", "--no-plots"]
    rc, out, err = run_cli(capsys, *args, "configs/lap.yaml", "--bag", "out/one/run.mcap", *extra)
    assert rc == 0, err
    assert "bag:" in out


@pytest.fixture
def simulated(workdir, capsys):
    _sim(capsys)
    return workdir / "out" / "one"


TOPICS = ["--pose-topic", "/adaptive/odom", "--reference-topic", "/reference/odom"]
TOPICS += ["--cmd-topic", "/adaptive/wheel_cmd", "--slip-topic", "/adaptive/slip"]
TOPICS += ["--slip-estimate-topic", "/adaptive/slip_estimate"]


@pytest.mark.parametrize("radius", [None, 0.1])
def test_score_of_a_sim_bag_equals_what_sim_reports_for_that_run(workdir, capsys, radius):
    # without robot.wheel_radius the commands are a Vector3Stamped in m/s, with it a
    # JointState in rad/s: both must give back the same commanded wheel speeds
    extra = [] if radius is None else ["--set", f"robot.wheel_radius={radius}"]
    _sim(capsys, *extra)
    d = workdir / "out" / "one"
    want = _metrics(d / "metrics.csv")
    rc, out, err = run_cli(
        capsys, "score", d / "run", *TOPICS, "--config", "configs/lap.yaml", *extra, "--json"
    )
    assert rc == 0, err
    got = json.loads(out)["metrics"]
    for metric in METRICS:
        if metric in ("slip_clip_fraction", "step_time_us", "virtual_tv"):
            assert got[metric] is None, metric  # a bag cannot tell: n/a, never 0
            continue
        assert got[metric] == pytest.approx(want[metric], rel=1e-6, abs=1e-9), metric


def test_a_sim_bag_read_as_a_reference_gives_the_csv_paths_numbers(simulated, workdir, capsys):
    with open(simulated / "trace.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    with open(workdir / "ref.csv", "w") as f:
        f.write("t,x,y\n" + "".join(f"{r['t']},{r['x_ref']},{r['y_ref']}\n" for r in rows))
    cfg = yaml.safe_load((workdir / "configs" / "lap.yaml").read_text())
    results = {}
    for name, trajectory in {
        "csv": {"kind": "csv", "path": "../ref.csv"},
        "bag": {"kind": "rosbag", "path": "../out/one/run", "topic": "/reference/odom"},
        "path": {"kind": "rosbag", "path": "../out/one/run", "topic": "/reference/path"},
    }.items():
        cfg["trajectory"] = trajectory
        (workdir / "configs" / f"{name}.yaml").write_text(yaml.safe_dump(cfg))
        args = ["sim", "--controller", "adaptive", "--no-plots", "--out", f"out/{name}"]
        rc, _, err = run_cli(capsys, *args, f"configs/{name}.yaml")
        assert rc == 0, err
        results[name] = _metrics(workdir / "out" / name / "metrics.csv")
    for metric, value in results["csv"].items():
        if metric == "step_time_us":  # a timing, not a result
            continue
        for name in ("bag", "path"):
            assert results[name][metric] == pytest.approx(value, rel=1e-6, abs=1e-12), (
                name,
                metric,
            )
