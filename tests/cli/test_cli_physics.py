"""``slipbench physics``: a tiny matrix writes its three files with finite numbers and the right
plant column; bad inputs are one line, exit 2, and nothing written.  The MuJoCo cells run in
the second tier (skipped without MuJoCo)."""

from __future__ import annotations

import csv
import json
import math
import os
import sys

import pytest

from ..conftest import ROOT, run_child, run_cli

SHORT = ["--set", "trajectory.duration=5"]


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def _check_files(out, plants, terrains, controllers):
    rows = _rows(out / "physics.csv")
    assert {r["plant"] for r in rows} == set(plants)
    for r in rows:
        # the kinematic plant has no floor; a physical plant's cell names its terrain
        assert (r["terrain"] == "") == (r["plant"] == "kinematic"), r
        assert r["terrain"] in {"", *terrains}
        assert r["controller"] in controllers
    finite = [r for r in rows if r["metric"] == "rms_e_y" and int(r["finished_runs"]) > 0]
    assert finite
    assert all(math.isfinite(float(r["mean"])) and float(r["mean"]) > 0 for r in finite)
    body = json.loads((out / "physics.json").read_text())
    assert body["plants"] == list(plants)
    assert [c["plant"] for c in body["cells"]][: len(plants)] == [
        p for p in plants for _ in ([None] if p == "kinematic" else terrains)
    ][: len(plants)]
    md = (out / "physics.md").read_text()
    assert md.startswith("# Physics study: paper\n")
    return rows, body, md


# a whole physics study (~10 s quiet): second tier
@pytest.mark.slow
def test_a_tiny_matrix_writes_its_tables(workdir, capsys):
    rc, out, err = run_cli(
        capsys,
        "physics",
        "configs/paper.yaml",
        "--terrains",
        "dry,ice",
        "--plants",
        "kinematic,traction",
        "--controllers",
        "canudas,adaptive",
        "--design-slip",
        "0.1,0.3",
        "--runs",
        "2",
        "--out",
        "p",
        *SHORT,
    )
    assert rc == 0, err
    rows, body, md = _check_files(
        workdir / "p", ("kinematic", "traction"), ("dry", "ice"), ("canudas", "adaptive")
    )
    assert len(rows) == 2 * (5 + 10 + 10)  # kinematic: 5 metrics, traction: 10, per controller
    assert [d["slip"] for d in body["designs"]] == [[0.1, 0.3]]
    assert body["runs"] == 2
    assert body["command"].startswith("slipbench physics configs/paper.yaml --terrains dry,ice")
    # the paper's range excludes 0: synth's warning, and compare's on grip, on stderr and in
    # the tables
    assert "slipbench: warning: design.slip [0.1, 0.3] excludes 0" in err
    clip = (
        "slipbench: warning: design.slip [0.1, 0.3], traction on dry: adaptive: the estimate "
        "was clipped into the design range design.slip [0.1, 0.3] in 100.0 % of samples"
    )
    assert clip in err
    assert clip in md
    assert "| traction | dry |" in out
    assert "tables: p/physics.md, physics.csv, physics.json" in out
    assert "Traction against MuJoCo" not in md


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (["--terrains", "dry,mud"], "--terrains: unknown name 'mud'; expected some of dry, damp"),
        (["--plants", "rigid"], "--plants: unknown name 'rigid'"),
        (["--runs", "0"], "Invalid value for '--runs': Input should be greater than or equal to 1"),
        (["--design-slip", "0.1"], "--design-slip: expected two numbers lo,hi"),
        (["--design-slip", "0.3,0.1"], "design.slip: lo 0.3 > hi 0.1"),
        (["--controllers", "pid"], "pid"),
    ],
)
@pytest.mark.bad_input
def test_a_bad_input_is_one_line_and_nothing_is_written(workdir, capsys, args, line):
    before = sorted(p.name for p in workdir.iterdir())
    rc, out, err = run_cli(
        capsys, "physics", "configs/paper.yaml", "--out", "p", "--plants", "traction", *args
    )
    assert rc in (2, 3), err
    assert rc == (3 if "lo 0.3" in line else 2)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("slipbench: error: ")
    assert line in lines[0]
    assert "Traceback" not in err + out
    assert sorted(p.name for p in workdir.iterdir()) == before  # nothing written
    assert not (workdir / "artifacts").exists() or not any((workdir / "artifacts").iterdir())


@pytest.mark.bad_input
def test_an_unknown_terrain_in_a_child_process_is_one_line_exit_2(workdir):
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "NUMBA_CACHE_DIR": os.environ.get("NUMBA_CACHE_DIR", str(ROOT / ".numba-cache")),
    }
    argv = [sys.executable, "-m", "slipbench", "physics", "configs/paper.yaml"]
    proc = run_child([*argv, "--terrains", "moon", "--out", "p"], cwd=workdir, env=env)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1
    assert proc.stderr.startswith("slipbench: error: --terrains: unknown name 'moon'")
    assert not (workdir / "p").exists()


@pytest.mark.slow
def test_the_tiny_matrix_on_every_plant(workdir, capsys):
    """With MuJoCo: the three plants, the agreement tables, MuJoCo's plant line."""
    pytest.importorskip("mujoco")
    rc, _out, err = run_cli(
        capsys,
        "physics",
        "configs/paper.yaml",
        "--terrains",
        "dry",
        "--controllers",
        "canudas,adaptive",
        "--design-slip",
        "0,0.25",
        "--runs",
        "1",
        "--out",
        "p",
        *SHORT,
    )
    assert rc == 0, err
    _, body, md = _check_files(
        workdir / "p", ("kinematic", "traction", "mujoco"), ("dry",), ("canudas", "adaptive")
    )
    (mj,) = [c for c in body["cells"] if c["plant"] == "mujoco"]
    assert mj["plant_line"].startswith("plant: mujoco (mu 1, c_rr 0, no patches; generated")
    assert "## Traction against MuJoCo" in md
    assert len(body["agreement"]) == 2 * 5
    assert "warning" not in err  # [0, 0.25] contains 0: no range or clip warning
