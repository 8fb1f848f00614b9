"""Robot presets and ``slipbench init``: commented configs that parse, match configs/robots/,
and certify at their native control rates."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

import slipbench
from slipbench.cli import main
from slipbench.closedloop import trajectories
from slipbench.config.load import parse_config
from slipbench.config.presets import PRESETS, derive_wheel_speed_ref, render_config

from ..conftest import ROOT

ROBOTS = [name for name in PRESETS if name != "paper"]


@pytest.mark.parametrize("name", list(PRESETS))
def test_every_preset_renders_a_config_that_parses_and_comments_every_key(name):
    text = render_config(name)
    cfg = parse_config(yaml.safe_load(text), name)
    assert cfg.name == name
    for line in text.splitlines():
        if line.strip() and not line.lstrip().startswith("#") and not line.endswith(":"):
            assert "#" in line, line  # every value says what it is


def test_the_paper_preset_is_the_paper_config():
    paper = slipbench.load_config(ROOT / "configs" / "paper.yaml")
    cfg = parse_config(yaml.safe_load(render_config("paper")), "paper")
    assert cfg.design_dict() == paper.design_dict()
    assert cfg.trajectory == paper.trajectory
    assert cfg.simulation == paper.simulation


@pytest.mark.parametrize("name", ROBOTS)
def test_configs_robots_hold_the_init_output_at_its_native_rate(name):
    """... and each is a stored regression case, so `slipbench regress` (the slow test
    tests/upkeep/test_regression.py) certifies it at that rate and checks its mu."""
    stored = (ROOT / "configs" / "robots" / f"{name}.yaml").read_text(encoding="utf-8")
    assert stored == render_config(name)
    cfg = parse_config(yaml.safe_load(stored), name)
    assert 0.01 <= cfg.sample_time <= 0.05
    case = json.loads((ROOT / "tests" / "regression" / f"{name}.json").read_text())
    assert case["config"] == f"configs/robots/{name}.yaml"


def test_wheel_speed_ref_from_the_trajectory_contains_it_with_the_margin():
    cfg = parse_config(yaml.safe_load(render_config("jackal")), "jackal")
    lo, hi = derive_wheel_speed_ref(cfg)
    t = trajectories.time_grid(cfg.trajectory.duration, cfg.sample_time)
    ref = trajectories.reference_wheels(cfg.trajectory, t, cfg.robot.wheel_base, (lo, hi))
    span = ref.max() - ref.min()
    np.testing.assert_allclose(lo, ref.min() - 0.1 * span, atol=1e-4)
    np.testing.assert_allclose(hi, ref.max() + 0.1 * span, atol=1e-4)
    derived = parse_config(yaml.safe_load(render_config("jackal", from_trajectory=True)), "j")
    assert derived.design.wheel_speed_ref == pytest.approx((lo, hi))


def test_init_writes_the_preset_and_refuses_to_overwrite(workdir, capsys):
    assert main(["init", "--robot", "turtlebot3_burger", "--out", "my.yaml"]) == 0
    assert (workdir / "my.yaml").read_text() == render_config("turtlebot3_burger")
    assert "next: slipbench synth my.yaml" in capsys.readouterr().out
    assert main(["init", "--out", "my.yaml"]) == 2
    assert "exists already" in capsys.readouterr().err
    assert main(["init", "--out", "my.yaml", "--force"]) == 0
    assert (workdir / "my.yaml").read_text() == render_config("paper")
