"""The design range on a real floor: the synth warning's rule and its checked suggestion, and
compare's rule on a metrics table."""

from __future__ import annotations

import pytest

from slipbench.closedloop.controllers import registry
from slipbench.closedloop.metrics import Summary
from slipbench.config import load_config
from slipbench.design.spec import DesignSpec
from slipbench.design.synthesis import synthesize
from slipbench.errors import DesignInfeasible
from slipbench.experiments import slip_range
from slipbench.experiments.slip_range import CHECKED, clip_warnings, range_warning, slip_aware

from ..conftest import PAPER_YAML, ROOT

AWARE = ("slip_compensated", "ltv_slip_compensated", "adaptive", "lmi_fixed", "adaptive_lp")


def test_the_paper_range_warns_with_the_checked_range_containing_zero(paper_config):
    text = range_warning(paper_config)
    assert text.startswith("design.slip [0.1, 0.3] excludes 0: ")
    assert "every slip estimate is clipped up to 0.1" in text
    assert "drives its wheels 11.1 % too fast" in text  # 1 / (1 - 0.1) = 1.111
    assert f"({', '.join(AWARE)})" in text
    assert text.endswith(
        "--set design.slip=[0,0.25] certifies for this design (mu 119.03; [0, 0.3] is infeasible)"
    )
    assert "\n" not in text


@pytest.mark.parametrize(
    "sets", [["design.slip=[0, 0.25]"], ["design.slip=[-0.1, 0.2]"], ["design.slip=[-0.2, 0]"]]
)
def test_a_range_containing_zero_does_not_warn(sets):
    assert range_warning(load_config(PAPER_YAML, sets)) is None


def test_a_range_that_is_no_range_is_left_to_its_refusal():
    assert range_warning(load_config(PAPER_YAML, ["design.slip=[0.3, 0.1]"])) is None
    assert range_warning(load_config(PAPER_YAML, ["design.slip=[0.1, 1.0]"])) is None


def test_a_braking_only_range_warns_of_wheels_too_slow():
    text = range_warning(load_config(PAPER_YAML, ["design.slip=[-0.3, -0.1]", "design.R=[5,5]"]))
    assert "clipped down to -0.1" in text
    assert "drives its wheels 9.09 % too slow" in text  # 1 - 1 / 1.1
    assert "e.g. --set design.slip=[-0.3,0] (not checked for this design" in text
    # on the paper's design the checked range containing 0 is the suggestion, whatever range
    text = range_warning(load_config(PAPER_YAML, ["design.slip=[-0.3, -0.1]"]))
    assert "clipped down to -0.1" in text
    assert text.endswith(
        "--set design.slip=[0,0.25] certifies for this design (mu 119.03; [0, 0.3] is infeasible)"
    )


def test_another_design_gets_no_unchecked_numbers():
    """Only the checked design gets the certified range; the same slip range on another robot
    (or other weights) gets the form of a range containing 0 and how to check it."""
    for sets in (["design.R=[5, 5]"], ["robot.wheel_base=0.6"], ["sample_time=0.05"]):
        text = range_warning(load_config(PAPER_YAML, sets))
        assert "certifies" not in text.replace("says whether it certifies", ""), sets
        assert text.endswith(
            "e.g. --set design.slip=[0,0.3] (not checked for this design: `slipbench synth "
            "--set design.slip=[0,0.3]` says whether it certifies)"
        )
    # the paper's design in another config (lap.yaml: the same robot and design keys)
    assert "certifies for this design" in range_warning(load_config(ROOT / "configs/lap.yaml"))


@pytest.mark.parametrize("checked", CHECKED)
def test_the_checked_ranges_certify_with_their_mu(checked):
    """What the warning claims, solved again: the suggestion certifies with the printed mu."""
    r = synthesize(DesignSpec.from_config(checked.config()))
    assert r.certificate.passed, r.certificate.failures
    assert checked.slip[0] <= 0.0 <= checked.slip[1]
    assert r.mu == pytest.approx(checked.mu, abs=0.005)  # printed to 5 digits


@pytest.mark.slow
@pytest.mark.parametrize("checked", CHECKED)
def test_the_wider_range_of_a_checked_one_is_infeasible(checked):
    with pytest.raises(DesignInfeasible):
        synthesize(DesignSpec.from_config(checked.refuted_config()))


def test_the_slip_aware_controllers_are_those_the_registry_marks_in_table_order():
    assert slip_aware() == AWARE
    assert slip_aware() == tuple(n for n in registry.names() if registry.get(n).reads_slip)


def _table(clip: float | None) -> dict:
    s = Summary(0.0, 0.0, 0.0, 0.0, 1) if clip is None else Summary(clip, 0.0, clip, clip, 20)
    return {"rms_e_y": Summary(0.01, 0.0, 0.01, 0.01, 20), "slip_clip_fraction": s}


def test_the_clip_rule_names_each_slip_aware_controller_above_half():
    summaries = {
        "canudas": _table(0.99),  # reads no slip: unbiased whatever the clip
        "slip_compensated": _table(0.873),
        "adaptive": _table(0.5),  # not above half
        "ltv_slip_compensated": _table(0.51),
        "adaptive_lp": _table(float("nan")),  # every run diverged: no figure, no claim
    }
    lines = clip_warnings(summaries, (0.1, 0.3))
    assert lines == (
        "slip_compensated: the estimate was clipped into the design range design.slip "
        "[0.1, 0.3] in 87.3 % of samples; the law is biased",
        "ltv_slip_compensated: the estimate was clipped into the design range design.slip "
        "[0.1, 0.3] in 51.0 % of samples; the law is biased",
    )


def test_the_clip_rule_skips_recorded_logs_and_uses_its_threshold(monkeypatch):
    summaries = {"adaptive": _table(0.2), "my_log": {"rms_e_y": _table(0.9)["rms_e_y"]}}
    assert clip_warnings(summaries, (0.0, 0.25)) == ()
    monkeypatch.setattr(slip_range, "CLIP_WARNING_FRACTION", 0.1)
    (line,) = clip_warnings(summaries, (0.0, 0.25))
    assert line.startswith("adaptive: the estimate was clipped into the design range design.slip")
    assert "[0, 0.25] in 20.0 % of samples" in line
