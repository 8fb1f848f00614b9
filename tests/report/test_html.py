"""The paper's claims of report.html, checked on plain summaries (no simulation)."""

from __future__ import annotations

from slipbench.closedloop.metrics import Summary
from slipbench.report.html import paper_claims


def _summaries(**means: float) -> dict:
    """``controller__metric=mean`` as a compare's summaries (3 runs each)."""
    out: dict = {}
    for key, mean in means.items():
        ctrl, metric = key.split("__")
        out.setdefault(ctrl, {})[metric] = Summary(mean, 0.0, mean, mean, 3)
    return out


PAPER = _summaries(
    canudas__rms_e_y=0.14,
    slip_compensated__rms_e_y=0.017,
    adaptive__rms_e_y=0.022,
    lmi_fixed__rms_e_y=0.001,  # a design: never among "the others"
    canudas__virtual_tv=35.0,
    slip_compensated__virtual_tv=22.9,
    adaptive__virtual_tv=10.6,
    adaptive__state_violation_fraction=0.0,
    adaptive__saturation_fraction=0.0,
)


def test_the_claims_name_the_papers_law_and_baselines_by_their_registry_roles():
    claims = {c.text: c for c in paper_claims(PAPER)}
    assert list(claims) == [
        "Slip-aware laws beat [8] (lateral error)",
        "The adaptive law has the smallest (lateral) error",
        "The adaptive law's virtual inputs are the smoothest",
        "The adaptive law keeps the state box and the input bound",
    ]
    beat = claims["Slip-aware laws beat [8] (lateral error)"]
    assert beat.holds is True
    assert beat.detail == "rms_e_y: adaptive 0.022, slip_compensated 0.017, canudas 0.14 m"
    smallest = claims["The adaptive law has the smallest (lateral) error"]
    assert smallest.holds is False  # [13] is more accurate here; lmi_fixed is not an "other"
    assert smallest.detail == "rms_e_y: adaptive 0.022 m; best other: slip_compensated 0.017 m"
    assert claims["The adaptive law's virtual inputs are the smoothest"].holds is True


def test_a_recorded_runs_column_counts_among_the_others_and_missing_roles_drop_their_claims():
    with_log = PAPER | _summaries(robot_log__rms_e_y=0.005)
    smallest = {c.text: c for c in paper_claims(with_log)}[
        "The adaptive law has the smallest (lateral) error"
    ]
    assert smallest.detail.endswith("best other: robot_log 0.005 m")
    without_8 = {k: v for k, v in PAPER.items() if k != "canudas"}
    assert "Slip-aware laws beat [8] (lateral error)" not in {
        c.text for c in paper_claims(without_8)
    }
