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


#: A physical plant that slips and skids: the traction plant on a low-friction floor.
TRACTION = ["--set", "simulation.plant=traction", "--set", "simulation.terrain.friction=0.2"]
TRACTION += ["--set", "trajectory.duration=10"]
SKID = ["--pose-topic", "/adaptive/odom", "--slip-topic", "/adaptive/slip"]
SKID += ["--lateral-skid-topic", "/adaptive/lateral_skid"]


@pytest.fixture(scope="module")
def traction_run(tmp_path_factory):
    """``sim --bag`` of adaptive on the traction plant (and the paper design's artefact),
    simulated once per module: ``artifacts/`` and ``out/tr/`` of a working directory."""
    import os
    import shutil

    from ..conftest import ROOT

    root = tmp_path_factory.mktemp("traction")
    shutil.copytree(ROOT / "configs", root / "configs")
    here = os.getcwd()
    os.chdir(root)
    try:
        from slipbench.cli import main

        args = ["sim", "--controller", "adaptive", "--out", "out/tr", "--no-plots"]
        assert main([*args, "--bag", "out/tr/run.mcap", *TRACTION]) == 0
    finally:
        os.chdir(here)
    return root


@pytest.fixture
def traction(workdir, traction_run):
    """The working directory with :func:`traction_run`'s artefact and run."""
    import shutil

    for name in ("artifacts", "out"):
        shutil.copytree(traction_run / name, workdir / name)
    return workdir / "out" / "tr"


def test_a_physical_plants_bag_scores_its_physics_metrics_as_sim_did(traction, capsys):
    from slipbench.closedloop.metrics import PHYSICS_METRICS

    d = traction
    want = _metrics(d / "metrics.csv")
    assert want["slip_outside_range_fraction"] > 0.5  # it slips and skids: a real check
    assert want["lateral_skid_max"] > 0.1
    scored = {}
    for name, argv in {"bag": [d / "run", *SKID], "csv": [d / "trace.csv"]}.items():
        rc, out, err = run_cli(capsys, "score", *argv, *TRACTION, "--json")
        assert rc == 0, err
        scored[name] = json.loads(out)
    for name, body in scored.items():
        assert body["units"]["lateral_skid_max"] == "m/s"
        for metric in PHYSICS_METRICS:
            got = body["metrics"][metric]
            assert got == pytest.approx(want[metric], rel=1e-9, abs=1e-12), (name, metric)
    # without the skid topic the bag is scored as a kinematic plant's: no physics metrics
    rc, out, err = run_cli(capsys, "score", d / "run", *SKID[:4], *TRACTION, "--json")
    assert rc == 0, err
    assert not set(PHYSICS_METRICS) & set(json.loads(out)["metrics"])
    # the skid without the slips: the largest skid, but no share of slips outside the range
    rc, out, err = run_cli(capsys, "score", d / "run", *SKID[:2], *SKID[4:], *TRACTION, "--json")
    assert rc == 0, err
    metrics = json.loads(out)["metrics"]
    assert metrics["slip_outside_range_fraction"] is None
    assert metrics["lateral_skid_max"] == pytest.approx(want["lateral_skid_max"], rel=1e-9)


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("topic", "needle"),
    [
        ("/adaptive/skid", "no topic '/adaptive/skid' (--lateral-skid-topic); the bag has:"),
        (
            "/adaptive/odom",
            "topic /adaptive/odom is nav_msgs/msg/Odometry, which cannot serve as the log's "
            "lateral_skid (--lateral-skid-topic): expected geometry_msgs/msg/Vector3Stamped",
        ),
    ],
)
def test_a_bad_lateral_skid_topic_is_one_line(traction, workdir, capsys, topic, needle):
    from .test_reliability import _check

    argv = ["score", "out/tr/run", *SKID[:4], "--lateral-skid-topic", topic, *TRACTION]
    _check(workdir, capsys, argv, 2, needle)
