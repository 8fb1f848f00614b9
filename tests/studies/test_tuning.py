"""The tuning study (studies/tuning.py): its designs and baselines, its verdict, and what it
adds to a sweep."""

from __future__ import annotations

from slipbench.experiments.sweep import Axis, SweepResult
from slipbench.report.sweep_figures import plot_tuning_frontier
from slipbench.studies import tuning

from ..experiments.test_sweep import _point


def test_the_studys_designs_and_baselines_are_the_registrys_roles():
    """The certified laws, and the slip-compensating laws that run no synthesised gain (the
    study's lists before the registry held the roles)."""
    assert tuning.designs() == ("adaptive", "lmi_fixed")
    assert tuning.baselines() == ("slip_compensated", "ltv_slip_compensated")


def test_tuning_verdict_names_the_best_design_at_equal_or_better_smoothness(tmp_path):
    base = {"slip_compensated__virtual_tv": 20.0, "slip_compensated__rms_e_y": 0.02}
    pts = [
        _point("certified", adaptive__virtual_tv=10.0, adaptive__rms_e_y=0.03, **base),
        _point("certified", adaptive__virtual_tv=19.0, adaptive__rms_e_y=0.018, **base),
        _point("certified", adaptive__virtual_tv=15.0, adaptive__rms_e_y=0.019, **base),
        _point("certified", adaptive__virtual_tv=30.0, adaptive__rms_e_y=0.001, **base),  # rough
        _point("infeasible"),  # no metrics, ignored
    ]
    labels = ["a", "b", "c", "d", "e"]
    (v,) = tuning.tuning_verdicts(labels, pts)
    assert (v.competitor, v.best, v.best_y, v.beats) == (
        "slip_compensated",
        ("b", "adaptive"),
        0.018,
        True,
    )
    assert v.smoothest[:2] == ("c", "adaptive")
    assert "BEATEN by adaptive at [b]" in v.line()
    pts[1] = _point("certified", adaptive__virtual_tv=19.0, adaptive__rms_e_y=0.025, **base)
    pts[2] = _point("certified", adaptive__virtual_tv=15.0, adaptive__rms_e_y=0.026, **base)
    (v,) = tuning.tuning_verdicts(labels, pts)
    assert not v.beats
    assert "not beaten" in v.line()
    assert plot_tuning_frontier(tmp_path, [p.row() for p in pts], tuned=tuning.designs()).exists()
    rows = [_point("infeasible").row()] * 5
    assert plot_tuning_frontier(tmp_path, rows, tuned=tuning.designs()) is None


def test_judged_attaches_the_verdicts_and_designs_the_sweep_then_writes(tmp_path):
    base = {"slip_compensated__virtual_tv": 20.0, "slip_compensated__rms_e_y": 0.02}
    pts = (
        _point("certified", adaptive__virtual_tv=19.0, adaptive__rms_e_y=0.018, **base),
        _point("certified", adaptive__virtual_tv=25.0, adaptive__rms_e_y=0.010, **base),
    )
    axes = (Axis("design.R", ([1, 1], [5, 5])),)
    plain = SweepResult(axes, (([1, 1],), ([5, 5],)), pts)
    assert (plain.verdicts, plain.tuned) == ((), ())
    names = {p.name for p in plain.write(tmp_path / "plain")}
    assert not {"verdict.md", "tuning_frontier.png"} & names  # the pipeline alone: no study
    judged = tuning.judged(plain)
    (verdict,) = judged.verdicts
    assert verdict.best == ("design.R=[1, 1]", "adaptive")
    assert judged.tuned == tuning.designs()
    written = {p.name: p for p in judged.write(tmp_path / "judged")}
    assert {"verdict.md", "tuning_frontier.png"} <= set(written)
    assert written["verdict.md"].read_text(encoding="utf-8") == f"- {verdict.line()}\n"
