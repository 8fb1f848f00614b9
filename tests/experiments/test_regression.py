"""The CI regression: stored cases reproduce; a perturbed stored value fails with a table."""

from __future__ import annotations

import json
import shutil

import pytest

from slipbench.cli import main
from slipbench.closedloop.metrics import METRICS
from slipbench.experiments.regression import compare_snapshots

from ..conftest import ROOT

STORE = ROOT / "tests" / "regression"


@pytest.fixture
def at_root(monkeypatch):
    monkeypatch.chdir(ROOT)


def run(capsys, *args):
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.slow
def test_every_stored_case_reproduces(at_root, capsys):
    assert len(list(STORE.glob("*.json"))) >= 3
    rc, out, err = run(capsys, "regress")
    assert rc == 0, out + err
    assert out.count(": ok") >= 3


@pytest.mark.slow
def test_a_perturbed_stored_metric_fails_with_a_table(at_root, capsys, tmp_path):
    data = json.loads((STORE / "paper.json").read_text())
    data["metrics"]["adaptive"]["rms_e_y"] *= 1.01
    data["mu"] *= 1 + 1e-4
    (tmp_path / "paper.json").write_text(json.dumps(data))
    rc, out, _ = run(capsys, "regress", "configs/paper.yaml", "--store", tmp_path)
    assert rc == 1
    assert "DRIFT in 2 quantities" in out
    header = next(line for line in out.splitlines() if line.startswith("case"))
    assert header.split() == ["case", "quantity", "stored", "now", "rel.change", "tol"]
    row = next(line for line in out.splitlines() if "adaptive.rms_e_y" in line)
    assert row.split()[0] == "paper"
    assert float(row.split()[4]) == pytest.approx(0.01 / 1.01, rel=1e-2)  # |now - stored|/stored
    assert any(line.split()[1] == "mu" for line in out.splitlines() if line.startswith("paper "))


def test_update_writes_and_reports_changes(at_root, capsys, tmp_path):
    shutil.copy(STORE / "low_slip.json", tmp_path / "low_slip.json")
    data = json.loads((tmp_path / "low_slip.json").read_text())
    data["metrics"]["canudas"]["wheel_tv"] += 1.0
    (tmp_path / "low_slip.json").write_text(json.dumps(data))
    rc, out, _ = run(capsys, "regress", "configs/low_slip.yaml", "--store", tmp_path, "--update")
    assert rc == 0
    assert "1 quantities changed" in out
    assert "canudas.wheel_tv" in out
    restored = json.loads((tmp_path / "low_slip.json").read_text())
    # the repository's case as stored, the rewritten one as now (it may hold metrics newer
    # than the stored case, which are not compared)
    assert compare_snapshots(json.loads((STORE / "low_slip.json").read_text()), restored) == []


def test_unknown_case_is_a_usage_error(at_root, capsys, tmp_path):
    rc, _, err = run(capsys, "regress", "configs/paper.yaml", "--store", tmp_path)
    assert rc == 2
    assert "no stored case" in err


def test_compare_snapshots_flags_each_kind_of_quantity():
    base = json.loads((STORE / "paper.json").read_text())
    assert compare_snapshots(base, base) == []
    moved = json.loads(json.dumps(base))
    moved["P"][0][0] *= 1 + 1e-3
    moved["gains"][6][1][2] *= 1 + 1e-2
    moved["metrics"]["canudas"]["rms_e_x"] *= 1 + 1e-5
    del moved["metrics"]["canudas"]["wheel_tv"]
    names = [d.quantity for d in compare_snapshots(base, moved)]
    assert names[0].startswith("P[0,0]")
    assert names[1].startswith("gains[6,1,2]")
    assert "canudas.rms_e_x" in names
    assert "canudas.wheel_tv (gone)" in names
    # inside every tolerance: no drift
    close = json.loads(json.dumps(base))
    close["mu"] *= 1 + 1e-7
    close["gains"][6][1][2] *= 1 + 1e-6
    close["metrics"]["canudas"]["rms_e_x"] *= 1 + 1e-8
    assert compare_snapshots(base, close) == []


def test_a_stored_null_metric_is_a_non_finite_value_not_a_missing_one():
    """The store writes NaN/inf as null (JSON has none): a null is compared as NaN (a drift
    against a number), never reported as a new or gone metric, and never a TypeError."""
    from slipbench.io import json_text

    base = json.loads((STORE / "paper.json").read_text())
    now = json.loads(json.dumps(base))
    now["metrics"]["canudas"]["rms_e_x"] = float("inf")
    stored = json.loads(json_text(now))
    assert stored["metrics"]["canudas"]["rms_e_x"] is None
    drifts = compare_snapshots(stored, base)
    assert [d.quantity for d in drifts] == ["canudas.rms_e_x"]


def test_compare_is_byte_identical_across_two_runs(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shutil.copy(ROOT / "configs" / "low_slip.yaml", tmp_path / "c.yaml")
    args = [
        "compare",
        "c.yaml",
        "--runs",
        "3",
        "--no-plots",
        "--controllers",
        "canudas,slip_compensated,adaptive",
    ]
    assert run(capsys, *args, "--out", "a")[0] == 0
    assert run(capsys, *args, "--out", "b")[0] == 0

    def without_timing(path):
        return [ln for ln in path.read_text().splitlines() if ",step_time_us," not in ln]

    a, b = (
        without_timing(tmp_path / "a" / "metrics.csv"),
        without_timing(tmp_path / "b" / "metrics.csv"),
    )
    assert len(a) == 1 + 3 * (len(METRICS) - 1)  # every metric but the timing
    assert a == b
