"""The result tables with a physical plant's metrics and plant line, and without them as before."""

from __future__ import annotations

import json

import numpy as np

from slipbench.closedloop.metrics import METRICS, PHYSICS_METRICS, Summary
from slipbench.closedloop.plants.body import Body, Physics, Terrain
from slipbench.report import tables


def _summaries(physical: bool) -> dict:
    names = [*METRICS, *(PHYSICS_METRICS if physical else ())]
    row = {m: Summary(0.5, 0.1, 0.4, 0.6, 3) for m in names}
    return {"canudas": row, "adaptive": dict(row)}


def test_a_kinematic_table_shows_the_metrics_alone_and_no_plant_line():
    s = _summaries(False)
    assert tables.metric_names(s) == tuple(METRICS)
    md = tables.metrics_markdown(s, "t")
    assert md == tables.metrics_markdown(s, "t", None)
    assert "plant:" not in md
    assert not any(m in md for m in PHYSICS_METRICS)
    assert tables.plant_line(None) is None
    assert tables.plant_meta(None) == {}


def test_a_physical_plants_table_adds_its_metrics_after_the_usual_and_says_the_plant():
    s = _summaries(True)
    assert tables.metric_names(s) == (*METRICS, *PHYSICS_METRICS)
    physics = Physics(
        "mujoco",
        Body.derive(0.5),
        Terrain(
            friction=0.3,
            patches=np.array([[0.0, 1.0, 0.0, 1.0]]),
            patch_friction=np.array([0.1]),
            patch_rolling_resistance=np.array([0.0]),
        ),
    )
    line = tables.plant_line(physics)
    assert line.startswith("plant: mujoco (mu 0.3, c_rr 0, 1 patch; generated robot: r 0.1 m")
    assert "physics step 0.001 s" in line
    md = tables.metrics_markdown(s, "t", line)
    rows = [ln.split(" |")[0] for ln in md.splitlines() if ln.startswith("| ")][1:]
    assert rows[-2:] == ["| slip_outside_range_fraction [-]", "| lateral_skid_max [m/s]"]
    assert md.index(line) < md.index("| metric [unit]")
    csv_rows = tables.metrics_csv(s).splitlines()
    assert len(csv_rows) == 1 + 2 * (len(METRICS) + len(PHYSICS_METRICS))
    body = json.loads(tables.metrics_json(s, tables.plant_meta(physics)))
    assert body["units"]["lateral_skid_max"] == "m/s"
    assert body["plant"]["terrain"]["patches"][0]["friction"] == 0.1
    per_run = {c: {m: np.array([0.1, 0.2]) for m in s[c]} for c in s}
    head = tables.per_run_csv(per_run).splitlines()[0].split(",")
    assert head[-2:] == list(PHYSICS_METRICS)


def test_a_log_column_without_physics_metrics_shows_n_a_there():
    s = _summaries(True)
    s["log"] = {m: Summary(0.2, float("nan"), float("nan"), float("nan"), 1) for m in METRICS}
    md = tables.metrics_markdown(s, "t")
    skid = next(ln for ln in md.splitlines() if ln.startswith("| lateral_skid_max"))
    assert skid.endswith("| n/a |")


def test_a_model_of_ones_own_is_named_in_the_plant_line():
    physics = Physics(
        "mujoco", Body.derive(0.5), options={"model": "/x/robot.xml", "timestep": 0.002}
    )
    line = tables.plant_line(physics)
    assert line.startswith("plant: mujoco (model /x/robot.xml, its own robot and floor")
    assert "physics step 0.002 s" in line
