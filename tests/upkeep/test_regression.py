"""The CI regression: stored cases reproduce; a perturbed stored value fails with a table."""

from __future__ import annotations

import json
import os
import platform
import shutil
import sys

import pytest

from slipbench.closedloop.metrics import METRICS
from slipbench.upkeep.regression import compare_snapshots

from ..conftest import ROOT, run_child, run_cli

STORE = ROOT / "tests" / "regression"


@pytest.fixture
def at_root(monkeypatch):
    monkeypatch.chdir(ROOT)


def test_every_stored_case_reproduces(at_root, capsys):
    assert len(list(STORE.glob("*.json"))) >= 3
    rc, out, err = run_cli(capsys, "regress")
    assert rc == 0, out + err
    assert out.count(": ok") >= 3


@pytest.mark.parametrize(
    ("where", "factor", "needle"),
    [("metric", 1 + 1e-5, "adaptive.rms_e_y (stored gains)"), ("mu", 1 + 1e-5, "mu")],
)
def test_a_change_of_1e_5_fails_with_a_table(at_root, capsys, tmp_path, where, factor, needle):
    """A stored metric or mu moved by 1e-5 relative is a drift (the tolerances are 1e-9 for a
    metric replayed from the stored gains and 1e-6 for mu), printed as a table row."""
    data = json.loads((STORE / "paper.json").read_text())
    if where == "metric":
        data["metrics"]["adaptive"]["rms_e_y"] *= factor
    else:
        data["design"]["mu"] *= factor
    (tmp_path / "paper.json").write_text(json.dumps(data))
    rc, out, _ = run_cli(capsys, "regress", "configs/paper.yaml", "--store", tmp_path)
    assert rc == 1
    assert "DRIFT in 1 quantities" in out
    header = next(line for line in out.splitlines() if line.startswith("case"))
    assert header.split() == ["case", "quantity", "stored", "now", "rel.change", "tol"]
    row = next(line for line in out.splitlines() if line.startswith("paper ") and needle in line)
    # mu: 1e-5 plus the solve's own spread on this CPU (up to 1.4e-7 across CPU kinds)
    assert float(row.split()[-2]) == pytest.approx(1e-5 / factor, rel=5e-2)


def test_update_writes_and_reports_changes(at_root, capsys, tmp_path):
    shutil.copy(STORE / "low_slip.json", tmp_path / "low_slip.json")
    data = json.loads((tmp_path / "low_slip.json").read_text())
    data["metrics"]["canudas"]["wheel_tv"] += 1.0
    (tmp_path / "low_slip.json").write_text(json.dumps(data))
    rc, out, _ = run_cli(
        capsys, "regress", "configs/low_slip.yaml", "--store", tmp_path, "--update"
    )
    assert rc == 0
    assert "1 quantities changed" in out
    assert "canudas.wheel_tv" in out
    restored = json.loads((tmp_path / "low_slip.json").read_text())
    # the rewritten case is what a fresh solve gives on this machine: against the repository's
    # case, the same design and the metrics within the fresh-gains tolerance (on another CPU
    # the gains, and so the metrics, differ from the stored ones)
    repo = json.loads((STORE / "low_slip.json").read_text())
    assert compare_snapshots(repo, restored, replay=repo["metrics"]) == []


def test_unknown_case_is_a_usage_error(at_root, capsys, tmp_path):
    rc, _, err = run_cli(capsys, "regress", "configs/paper.yaml", "--store", tmp_path)
    assert rc == 2
    assert "no stored case" in err


def _broken_gains(data):
    data["stored_gains"]["gains"][0][0][0] *= -3.0  # no longer a stabilising gain


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("damage", "needle"),
    [
        (lambda d: d.update(schema="slipbench.regression/1"), "regress --update CONFIG"),
        (lambda d: d.update(schema="slipbench.regression/9"), "expected 'slipbench.regression/2'"),
        (lambda d: d.pop("stored_gains"), "not a complete regression file"),
        (lambda d: d["stored_gains"].update(P=[[1.0]]), "stored gains are not usable"),
        (_broken_gains, "no longer pass the certificate"),
        (None, "not a readable regression file"),
    ],
    ids=["old-schema", "other-schema", "incomplete", "misshapen", "uncertified", "damaged"],
)
def test_a_store_that_cannot_be_trusted_is_refused_in_one_line(
    at_root, capsys, tmp_path, damage, needle
):
    """Another schema, a damaged file, or stored gains that no longer certify: one line on
    stderr and exit 2, never a silent pass."""
    data = json.loads((STORE / "paper.json").read_text())
    if damage is None:
        (tmp_path / "paper.json").write_text(json.dumps(data)[:-200])
    else:
        damage(data)
        (tmp_path / "paper.json").write_text(json.dumps(data))
    before = (tmp_path / "paper.json").read_bytes()
    rc, out, err = run_cli(capsys, "regress", "--store", tmp_path)
    assert rc == 2, out + err
    assert needle in err
    assert len(err.strip().splitlines()) == 1
    assert (tmp_path / "paper.json").read_bytes() == before


def test_compare_snapshots_flags_each_kind_of_quantity():
    base = json.loads((STORE / "low_slip.json").read_text())
    assert compare_snapshots(base, base) == []
    moved = json.loads(json.dumps(base))
    moved["design"]["mu"] *= 1 + 1e-5
    moved["design"]["mu_fixed"] *= 1 + 1e-5
    moved["design"]["status"] = "optimal_inaccurate"
    first = next(iter(moved["design"]["certificate"]))
    moved["design"]["certificate"][first] = False
    moved["design"]["figures"]["performance_max_level"] += 1e-6
    moved["metrics"]["canudas"]["rms_e_x"] *= 1 + 1e-5
    del moved["metrics"]["canudas"]["wheel_tv"]
    names = [d.quantity for d in compare_snapshots(base, moved)]
    assert names[:2] == ["mu", "mu_fixed"]
    assert "status 'optimal' -> 'optimal_inaccurate'" in names
    assert f"certificate '{first}' passed True -> False" in names
    assert "certificate performance_max_level (abs.)" in names
    assert "canudas.rms_e_x (stored gains)" in names
    assert "canudas.wheel_tv (gone)" in names
    # the gains and P are not compared: a different minimiser of (40) is not a drift
    other = json.loads(json.dumps(base))
    other["stored_gains"]["gains"][6][1][2] *= 1 + 1e-2
    other["stored_gains"]["P"][0][0] *= 1 + 1e-3
    assert compare_snapshots(base, other) == []
    # inside every tolerance: no drift
    close = json.loads(json.dumps(base))
    close["design"]["mu"] *= 1 + 1e-7
    close["design"]["figures"]["spectral_radius_max"] += 1e-5
    close["metrics"]["canudas"]["rms_e_x"] *= 1 + 1e-10
    assert compare_snapshots(base, close) == []


def test_fresh_gains_are_held_to_their_measured_spread_not_to_round_off():
    """Metrics from freshly solved gains (another minimiser of (40) on another CPU) pass
    within FRESH_GAINS_RTOL of the stored ones; the stored-gains replay stays at 1e-9."""
    from slipbench.upkeep.regression import FRESH_GAINS_RTOL, STORED_GAINS_RTOL

    base = json.loads((STORE / "paper.json").read_text())
    fresh = json.loads(json.dumps(base))
    fresh["metrics"]["adaptive"]["rms_e_y"] *= 1 + FRESH_GAINS_RTOL["rms_e_y"] / 2
    assert compare_snapshots(base, fresh, replay=base["metrics"]) == []
    fresh["metrics"]["adaptive"]["rms_e_y"] *= 1 + 3 * FRESH_GAINS_RTOL["rms_e_y"]
    assert [d.quantity for d in compare_snapshots(base, fresh, replay=base["metrics"])] == [
        "adaptive.rms_e_y (fresh gains)"
    ]
    replay = json.loads(json.dumps(base["metrics"]))
    replay["adaptive"]["rms_e_y"] *= 1 + 10 * STORED_GAINS_RTOL
    names = [d.quantity for d in compare_snapshots(base, base, replay=replay)]
    assert names == ["adaptive.rms_e_y (stored gains)"]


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
    assert [d.quantity for d in drifts] == ["canudas.rms_e_x (stored gains)"]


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
    assert run_cli(capsys, *args, "--out", "a")[0] == 0
    assert run_cli(capsys, *args, "--out", "b")[0] == 0

    def without_timing(path):
        return [ln for ln in path.read_text().splitlines() if ",step_time_us," not in ln]

    a, b = (
        without_timing(tmp_path / "a" / "metrics.csv"),
        without_timing(tmp_path / "b" / "metrics.csv"),
    )
    assert len(a) == 1 + 3 * (len(METRICS) - 1)  # every metric but the timing
    assert a == b


#: The OpenBLAS kernels of other CPU kinds that an x86-64 CPU of today can execute.
CORETYPES = ("Haswell", "Sandybridge", "Nehalem", "Prescott")


@pytest.mark.slow
@pytest.mark.skipif(
    platform.machine() not in ("x86_64", "AMD64"),
    reason="OPENBLAS_CORETYPE names x86-64 kernels; this CPU is not x86-64",
)
@pytest.mark.parametrize("coretype", CORETYPES)
def test_the_store_holds_under_another_cpus_blas_kernels(coretype):
    """`slipbench regress` passes with OpenBLAS running another CPU kind's kernels (other sums,
    other LMI minimisers), i.e. the store holds on a machine of that kind."""
    env = {**os.environ, "OPENBLAS_CORETYPE": coretype}
    proc = run_child(
        [sys.executable, "-m", "slipbench", "regress"],
        cwd=ROOT,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.count(": ok") == len(list(STORE.glob("*.json")))


PHYSICS = STORE / "physics"


def test_a_mujoco_case_is_held_to_its_plants_tolerance_and_records_its_plant():
    """The MuJoCo case (tests/regression/physics/mujoco.json) records its plant; its metrics
    pass within PLANT_RTOL from the stored gains (not the kinematic cases' 1e-9) and fail
    beyond it; a case whose plant changed is a drift."""
    from slipbench.upkeep.regression import PLANT_RTOL, STORED_GAINS_RTOL

    base = json.loads((PHYSICS / "mujoco.json").read_text())
    assert base["plant"] == "mujoco"
    assert "slip_outside_range_fraction" in base["metrics"]["canudas"]
    kinematic = json.loads((STORE / "paper.json").read_text())
    assert "plant" not in kinematic  # the kinematic cases' files are as they were
    rtol = PLANT_RTOL["mujoco"]
    assert rtol > STORED_GAINS_RTOL
    near = json.loads(json.dumps(base))
    near["metrics"]["adaptive"]["rms_e_y"] *= 1 + rtol / 2
    assert compare_snapshots(base, near) == []
    far = json.loads(json.dumps(base))
    far["metrics"]["adaptive"]["rms_e_y"] *= 1 + 3 * rtol
    assert [d.quantity for d in compare_snapshots(base, far)] == ["adaptive.rms_e_y (stored gains)"]
    moved = json.loads(json.dumps(base))
    del moved["plant"]
    assert [d.quantity for d in compare_snapshots(base, moved)] == ["plant 'mujoco' -> None"]
    # the same relative change on a kinematic case is a drift
    kin = json.loads(json.dumps(kinematic))
    kin["metrics"]["adaptive"]["rms_e_y"] *= 1 + rtol / 2
    assert len(compare_snapshots(kinematic, kin)) == 1


@pytest.mark.slow
def test_the_mujoco_case_reproduces(at_root, capsys):
    """`slipbench regress configs/mujoco.yaml --store tests/regression/physics` (MuJoCo pinned
    by the physics extra, which the second tier installs)."""
    pytest.importorskip("mujoco")
    rc, out, err = run_cli(
        capsys, "regress", "configs/mujoco.yaml", "--store", "tests/regression/physics"
    )
    assert rc == 0, out + err
    assert "mujoco: mu 119.034, 8 controllers x 19 metrics, 3 runs, seed 0: ok" in out
