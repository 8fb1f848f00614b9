"""Design-space sweeps: grid parsing, point evaluation, the cache, and Dask vs serial."""

from __future__ import annotations

import csv
import json

import pytest

from slipbench.cli import main
from slipbench.config import read_yaml
from slipbench.errors import ConfigError, UsageError
from slipbench.experiments.sweep import (
    TIMING_COLUMNS,
    Axis,
    CompareRequest,
    PointStatus,
    SweepPoint,
    cache_key,
    evaluate_point,
    grid_points,
    parse_axis,
    parse_grid_file,
    point_configs,
    rows_to_csv,
)

from ..conftest import PAPER_YAML

GRID = ["--grid", "design.slip.1=0.2:0.45:0.05", "--grid", "design.R=[1,1],[10,10]"]


def test_parse_axis_range_includes_stop_and_rounds():
    a = parse_axis("design.slip.1=0.2:0.45:0.05")
    assert a.key == "design.slip.1"
    assert a.values == (0.2, 0.25, 0.3, 0.35, 0.4, 0.45)


def test_parse_axis_lists_of_yaml_values():
    assert parse_axis("design.R=[1,1],[10,10],[100,100]").values == ([1, 1], [10, 10], [100, 100])
    assert parse_axis("design.model=paper,jacobian").values == ("paper", "jacobian")
    assert parse_axis("sample_time=0.1").values == (0.1,)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("design.slip.1", "expected dotted.key=start:stop:step"),
        ("design.slip.1=0.3:0.2:0.05", "stop >= start"),
        ("design.slip.1=0.1:0.2:0", "step > 0"),
        ("design.R=[1,", "not valid YAML"),
    ],
)
def test_bad_axes(text, needle):
    with pytest.raises(ConfigError, match=None) as info:
        parse_axis(text)
    assert needle in str(info.value)


def test_grid_file_and_product_order():
    axes = parse_grid_file(
        {"grid": {"design.slip.1": "0.2:0.3:0.05", "design.R": [[1, 1], [5, 5]]}}, "g.yaml"
    )
    assert [a.key for a in axes] == ["design.slip.1", "design.R"]
    pts = grid_points(axes)
    assert len(pts) == 6
    assert pts[0] == (0.2, [1, 1])
    assert pts[1] == (0.2, [5, 5])  # the last axis varies fastest
    with pytest.raises(ConfigError, match="expected a mapping with one key 'grid'"):
        parse_grid_file({"axes": {}}, "g.yaml")


def test_a_malformed_grid_point_names_the_point():
    axes = [Axis("design.slip.1", (0.2, "lots"))]
    with pytest.raises(ConfigError) as info:
        point_configs(read_yaml(PAPER_YAML), axes)
    assert "grid point design.slip.1='lots'" in str(info.value)


def test_cache_key_depends_on_design_and_compare_settings_only():
    c = point_configs(read_yaml(PAPER_YAML), [Axis("name", ("a", "b"))])
    assert cache_key(c[0], None) == cache_key(c[1], None)  # the name is not the design
    request = CompareRequest(runs=2, seed=0, controllers=("canudas",))
    assert cache_key(c[0], None) != cache_key(c[0], request)
    gains = point_configs(read_yaml(PAPER_YAML), [Axis("controllers.canudas.zeta", (0.6, 0.9))])
    assert cache_key(gains[0], None) == cache_key(gains[1], None)  # not a design change
    assert cache_key(gains[0], request) != cache_key(gains[1], request)  # but it changes compare


def test_evaluate_point_statuses():
    cfgs = point_configs(read_yaml(PAPER_YAML), [Axis("design.slip.1", (0.3, 0.35, 0.45))])
    ok, infeasible, refused = (evaluate_point(c, None) for c in cfgs)
    assert ok.status is PointStatus.CERTIFIED
    assert ok.mu == pytest.approx(147.673, rel=1e-3)
    assert ok.certificate["input_margin_min"] > 0
    assert infeasible.status is PointStatus.INFEASIBLE
    assert infeasible.reason.startswith("it becomes feasible without the input constraints")
    assert refused.status is PointStatus.REFUSED
    assert "eta_bar" in refused.reason
    assert "-0.2273 <= 0" in refused.reason
    assert refused.eta_bar == pytest.approx(2.5 - 1.5 / (1 - 0.45))


def test_a_point_survives_its_cache_file_round_trip():
    cfg = point_configs(read_yaml(PAPER_YAML), [Axis("design.slip.1", (0.45,))])[0]
    point = evaluate_point(cfg, None)
    again = SweepPoint.from_json(json.loads(json.dumps(point.to_json())))
    assert again == point


def test_a_cached_point_with_non_finite_numbers_is_valid_json_and_reads_back():
    """The cache writes NaN/inf as null (JSON has none) and reads a null number back as NaN."""
    from slipbench.io import json_text

    inf, nan = float("inf"), float("nan")
    point = SweepPoint(
        PointStatus.CERTIFIED,
        mu=1.5,
        eta_bar=0.5,
        certificate={"state_margin_min": nan},
        timings={"solve_s": 0.1},
        metrics={"adaptive": {"rms_e_y": inf, "iae_e_y": 0.25}},
    )
    text = json_text(point.to_json(), sort_keys=True)
    assert "NaN" not in text
    assert "Infinity" not in text
    again = SweepPoint.from_json(json.loads(text))
    assert again.metrics["adaptive"]["iae_e_y"] == 0.25
    assert again.metrics["adaptive"]["rms_e_y"] != again.metrics["adaptive"]["rms_e_y"]  # NaN
    assert again.certificate["state_margin_min"] != again.certificate["state_margin_min"]
    assert (again.mu, again.eta_bar, again.timings) == (1.5, 0.5, {"solve_s": 0.1})


def read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def without_timings(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


SWEEP = ("sweep", "configs/paper.yaml")


@pytest.mark.slow
def test_local_dask_cluster_gives_the_serial_result_bit_for_bit(workdir, capsys):
    """A real LocalCluster (2 worker processes, loopback) against --scheduler none (the CLI's
    ``--scheduler local --workers 2``, its default named)."""
    rc = main(
        [*SWEEP, *GRID, "--scheduler", "local", "--workers", "2", "--out", "dask", "--cache", "c1"]
    )
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "sweep of 12 points over design.slip.1, design.R on a local Dask cluster" in out
    rc = main(
        [
            "sweep",
            "configs/paper.yaml",
            *GRID,
            "--scheduler",
            "none",
            "--out",
            "serial",
            "--cache",
            "c2",
        ]
    )
    assert rc == 0
    capsys.readouterr()
    dask_rows, serial_rows = (
        read(workdir / "dask" / "sweep.csv"),
        read(workdir / "serial" / "sweep.csv"),
    )
    assert len(dask_rows) == 12
    assert without_timings(dask_rows) == without_timings(serial_rows)
    statuses = [r["status"] for r in serial_rows]
    assert statuses.count("certified") == 6
    assert statuses.count("infeasible") == 2
    assert statuses.count("refused") == 4
    for r in serial_rows:
        if float(r["design.slip.1"]) >= 0.4:  # eta_bar = 2.5 - 1.5/(1 - i^M) <= 0
            assert r["status"] == "refused"
            assert r["reason"].startswith("eta_bar = v^M - v_ref^M/(1 - i^M)")
    for fig in ("sweep_mu.png", "frontier.png"):
        assert (workdir / "dask" / fig).stat().st_size > 5000


def test_cached_points_are_not_recomputed_and_force_recomputes(workdir, capsys):
    args = [
        "sweep",
        "configs/paper.yaml",
        "--grid",
        "design.R=[5,5],[10,10]",
        "--scheduler",
        "none",
        "--cache",
        "c",
    ]
    assert main([*args, "--out", "a"]) == 0
    assert "2 certified now, 0 not certified, 0 from the cache" in capsys.readouterr().out
    assert main([*args, "--out", "b", "--grid", "design.slip.1=0.3,0.45"]) == 0
    out = capsys.readouterr().out
    # the new axis makes 4 points; (0.3, [5,5]) and (0.3, [10,10]) are the old ones (the
    # config's slip is [0.1, 0.3]) and the two with 0.45 are refused (eta_bar < 0)
    assert "0 certified now, 2 not certified, 2 from the cache" in out
    assert main([*args, "--out", "c2", "--force"]) == 0
    assert "0 from the cache" in capsys.readouterr().out
    a = without_timings(read(workdir / "a" / "sweep.csv"))
    c = without_timings(read(workdir / "c2" / "sweep.csv"))
    assert a == c


def test_sweep_with_compare_records_metric_means(workdir, capsys):
    rc = main(
        [
            "sweep",
            "configs/paper.yaml",
            "--grid",
            "design.R=[5,5],[10,10]",
            "--scheduler",
            "none",
            "--compare",
            "--runs",
            "2",
            "--controllers",
            "slip_compensated,adaptive",
            "--set",
            "trajectory.duration=10",
            "--metric",
            "adaptive.rms_e_y",
            "--out",
            "o",
            "--cache",
            "c",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    rows = read(workdir / "o" / "sweep.csv")
    assert float(rows[0]["adaptive.rms_e_y"]) > 0
    assert float(rows[1]["slip_compensated.rms_e_y"]) > 0
    assert (workdir / "o" / "sweep_adaptive_rms_e_y.png").exists()


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ([], "no grid"),
        (["--grid", "design.slip.1=0.3:0.1:0.1"], "stop >= start"),
        (["--grid", "design.slipp=1,2"], "design.slipp: unknown key"),
        (["--grid", "design.R=[1,1]", "--scheduler", "tcp://x:1", "--workers", "2"], "--workers"),
        (["--grid", "design.R=[1,1]", "--compare", "--controllers", "pid"], "unknown controller"),
    ],
)
def test_bad_sweep_arguments(workdir, capsys, args, needle):
    rc = main(
        ["sweep", "configs/paper.yaml", *args, "--scheduler", "none"]
        if "--scheduler" not in args
        else ["sweep", "configs/paper.yaml", *args]
    )
    err = capsys.readouterr().err
    assert rc == 2
    assert needle in err
    assert err.count("\n") == 1
    assert sorted(p.name for p in workdir.iterdir()) == ["configs"]


def _point(status, **metrics):
    from slipbench.experiments.sweep import PointStatus, SweepPoint

    table = {}
    for key, value in metrics.items():
        ctrl, metric = key.rsplit("__", 1)
        table.setdefault(ctrl, {})[metric] = value
    return SweepPoint(PointStatus(status), mu=1.0, metrics=table)


def test_a_point_row_is_the_sweep_csv_row_without_the_axes():
    point = _point("certified", adaptive__rms_e_y=0.02, lmi_fixed__mu=3.0)
    row = point.row()
    assert row["status"] == "certified"
    assert row["adaptive.rms_e_y"] == 0.02
    assert row["lmi_fixed.mu"] == 3.0
    text = rows_to_csv([Axis("design.R", ([1, 1],))], [([1, 1],)], [point])
    header, line = (next(csv.reader([t])) for t in text.splitlines())
    assert dict(zip(header, line, strict=True)) == {
        "design.R": "[1, 1]",
        **{k: "" for k in header[1:]},
        "status": "certified",
        "cached": "false",
        "mu": "1.0",
        "adaptive.rms_e_y": "0.02",
        "lmi_fixed.mu": "3.0",
    }


def test_sweep_figures_draw_plain_rows(tmp_path):
    """The report takes plain data (no sweep type): axes as (key, values, labels), rows as
    mappings; a list-valued axis is placed by index with its labels."""
    from slipbench.report.sweep_figures import plot_sweep

    axes = [("design.slip.1", (0.2, 0.3), ("0.2", "0.3")), ("design.R", ([1], [2]), ("[1]", "[2]"))]
    rows = [
        {"status": "certified", "mu": 1.0},
        {"status": "certified", "mu": 2.0},
        {"status": "infeasible", "mu": 9.0},
        {"status": "refused"},
    ]
    paths = plot_sweep(tmp_path, axes, rows)
    assert [p.name for p in paths] == ["sweep_mu.png", "frontier.png"]
    assert all(p.stat().st_size > 5000 for p in paths)
    assert [p.name for p in plot_sweep(tmp_path, axes[:1], rows[:2], "mu")] == [
        "sweep_mu.png",
        "frontier.png",
    ]


def test_report_imports_nothing_from_experiments():
    import subprocess
    import sys

    code = (
        "import sys, slipbench.report.sweep_figures, slipbench.report.figures, "
        "slipbench.report.html; "
        "print([m for m in sys.modules if m.startswith('slipbench.experiments')])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_sweep_parquet_is_written_atomically(tmp_path, monkeypatch):
    """A failure while writing sweep.parquet leaves no half-written file (pyarrow is faked:
    it is not a dependency)."""
    import sys
    import types

    import slipbench

    def read_csv(path):
        return path.read_text()

    def write_table(table, where):
        with open(where, "w") as f:
            f.write("PAR1 half a file")
        msg = "disk full"
        raise RuntimeError(msg)

    pyarrow = types.ModuleType("pyarrow")
    pyarrow.csv = types.SimpleNamespace(read_csv=read_csv)
    pyarrow.parquet = types.SimpleNamespace(write_table=write_table)
    monkeypatch.setitem(sys.modules, "pyarrow", pyarrow)
    monkeypatch.setitem(sys.modules, "pyarrow.csv", pyarrow.csv)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", pyarrow.parquet)
    axes = (Axis("design.R", ([1, 1],)),)
    result = slipbench.SweepResult(axes, (([1, 1],),), (_point("certified"),))
    with pytest.raises(RuntimeError, match="disk full"):
        result.write(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.csv"]


def test_a_sweep_result_draws_the_figures_it_writes(tmp_path):
    import slipbench

    axes = (Axis("design.R", ([1, 1], [5, 5])),)
    base = slipbench.load_config(PAPER_YAML)
    points = (([1, 1],), ([5, 5],))
    result = slipbench.SweepResult(axes, points, (_point("certified"),) * 2, base)
    written = result.write(tmp_path / "all", report="slipbench sweep")
    drawn = result.plot(tmp_path / "plots")
    pngs = [p.name for p in written if p.suffix == ".png"]
    assert pngs
    assert [p.name for p in drawn] == pngs
    assert written[-1].name == "report.html"
    with pytest.raises(UsageError, match="--metric 'nope'"):
        result.plot(tmp_path / "plots", metric="nope")
