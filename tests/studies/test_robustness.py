"""The slip-estimation study (studies/robustness.py, report/robustness.py, the command)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from slipbench.cli import main
from slipbench.report.robustness import robustness_markdown
from slipbench.studies import robustness as rob

from ..cli.test_reliability import _check


def _case(**over) -> rob.CaseResult:
    base = {
        "label": "c",
        "sample_time": 0.1,
        "slip_std": 0.01,
        "nominal_mu": 147.7,
        "nominal_tolerated": 0.012,
        "nominal_refuted": float("inf"),
        "designs": (
            rob.DesignPoint(0.005, True, 170.0, 0.015),
            rob.DesignPoint(0.05, False, reason="infeasible | (35)"),
        ),
        "largest_certified": 0.005,
        "closed_loop_delta": 0.005,
        "closed_loop": (
            rob.ClosedLoopRow("nominal", "paper", dict.fromkeys(rob.METRICS, 0.5)),
            rob.ClosedLoopRow("robust 0.005", "paper", dict.fromkeys(rob.METRICS, float("nan"))),
        ),
        "initial_error": (0.1, -0.1, 0.05),
        "runs": 3,
        "exceed_share": 0.25,
        "exceed_samples": 400,
    }
    return rob.CaseResult(**(base | over))


def test_the_markdown_labels_what_is_not_a_number_and_escapes_table_cells():
    md = robustness_markdown([_case()])
    assert "| c | 147.7 | 0.012 (n/a) | 0.005 | 170 | 25.0 % of 400 |" in md
    assert "infeasible \\| (35)" in md
    assert "| robust 0.005 | paper | n/a | n/a |" in md
    assert "inf" not in md.replace("infeasible", "")


def test_the_json_has_null_for_non_finite_numbers(tmp_path):
    from slipbench.report.robustness import write_robustness

    paths = write_robustness([_case()], tmp_path)
    assert sorted(p.name for p in paths) == ["mu_vs_delta.png", "robustness.json", "robustness.md"]
    body = json.loads((tmp_path / "robustness.json").read_text(), parse_constant=pytest.fail)
    assert body[0]["nominal_slip_error_refuted"] is None
    assert body[0]["robust_designs"][0]["mu"] == 170.0


@pytest.mark.slow
def test_the_command_writes_the_study_of_one_config(workdir, capsys, monkeypatch):
    monkeypatch.setattr(rob, "DELTA_GRID", (0.005, 0.25))  # 0.25: refused, no solve
    monkeypatch.setattr(rob, "BISECTION_STEPS", 0)
    rc = main(["robustness", "configs/paper.yaml", "--runs", "3", "--out", "out"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    body = json.loads((workdir / "out" / "robustness.json").read_text())
    (case,) = body
    assert case["largest_certified_slip_error"] == 0.005
    assert [d["certified"] for d in case["robust_designs"]] == [True, False]
    assert len(case["closed_loop"]) == 4
    assert 0 < case["nominal_slip_error_tolerated"] < case["nominal_slip_error_refuted"]
    share = case["share_of_samples_beyond_nominal_tolerance"]
    assert 0 < share < 1
    # the bounded runs really are bounded, the Gaussian ones are not
    rows = {(r["design"], r["noise"].split()[0]): r["values"] for r in case["closed_loop"]}
    assert rows[("nominal", "bounded")]["slip_error_max"] <= 0.005 + 1e-12
    assert rows[("nominal", "paper")]["slip_error_max"] > 0.005
    assert np.isfinite(rows[("robust 0.005", "paper")]["rms_e_y"])
    assert "largest delta certified robustly 0.005" in out


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["robustness", "--runs", "0"], "--runs"),
        (["robustness", "missing.yaml"], "missing.yaml"),
        (["robustness", "configs/paper.yaml", "--seed", "-1"], "--seed"),
    ],
    ids=["runs-0", "missing-config", "negative-seed"],
)
def test_bad_inputs_are_refused_before_any_solve(workdir, capsys, argv, needle):
    _check(workdir, capsys, argv, 2, needle)
