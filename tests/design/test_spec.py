"""Refusal of meaningless designs before any solve."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slipbench.config import load_config
from slipbench.design.spec import DesignSpec, eta_bar
from slipbench.errors import DesignRefused

from ..conftest import PAPER_YAML


def test_eta_bar_of_the_paper():
    assert eta_bar(2.5, 1.5, 0.3) == pytest.approx(2.5 - 1.5 / 0.7, rel=1e-15)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        (["design.slip=[0.1, 0.5]"], "eta_bar"),
        (["design.slip=[0.3, 0.1]"], "design.slip: lo 0.3 > hi 0.1"),
        (["design.slip=[0.1, 1.0]"], "design.slip: hi must be < 1"),
        (["design.slip=[-0.1, 0.2]"], "design.slip: lo must be >= 0"),
        (["design.wheel_speed_ref=[1.5, 0.4]"], "lo 1.5 > hi 0.4"),
        (["design.wheel_speed_ref=[0.0, 0.4]"], "wheel_speed_ref: lo must be > 0"),
        (["sample_time=0"], "sample_time must be > 0"),
        (["robot.wheel_base=-0.5"], "robot.wheel_base must be > 0"),
        (["robot.max_wheel_speed=0"], "robot.max_wheel_speed must be > 0"),
        (["design.Q=[[1,0,0],[0,-1,0],[0,0,1]]"], "design.Q must be positive semidefinite"),
        (["design.Q=[[1,1,0],[0,1,0],[0,0,1]]"], "design.Q must be symmetric"),
        (["design.R=[1, 0]"], "design.R must be positive definite"),
        (["design.performance_box=[1.2, 0.3, 0.17]"], "not inside the state box"),
        (["design.error_max=[1, 0, 0.5]"], "design.error_max must be > 0"),
    ],
)
def test_refusals_name_the_numbers(override, needle):
    cfg = load_config(PAPER_YAML, override)
    with pytest.raises(DesignRefused, match=None) as info:
        DesignSpec.from_config(cfg)
    assert needle in str(info.value)
    assert "\n" not in str(info.value)


def test_eta_bar_refusal_names_the_values():
    cfg = load_config(PAPER_YAML, ["design.slip=[0.1, 0.5]"])
    with pytest.raises(DesignRefused) as info:
        DesignSpec.from_config(cfg)
    assert "2.5 - 1.5/(1 - 0.5) = -0.5 <= 0" in str(info.value)


def test_Q_psd_singular_is_accepted():
    """A positive semi-definite Q with a zero weight is a valid design (the certificate then
    rests its strictness on the spectral radius); it reaches the spec as given."""
    spec = DesignSpec.from_config(load_config(PAPER_YAML, ["design.Q=[1, 1, 0]"]))
    assert_allclose(spec.Q, np.diag([1.0, 1.0, 0.0]), rtol=0, atol=0)
    assert_allclose(np.linalg.eigvalsh(spec.Q), [0.0, 1.0, 1.0], rtol=0, atol=0)
