"""Shared fixtures: the paper config and one solved design per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

from slipbench.config import load_config
from slipbench.spec import DesignSpec
from slipbench.synthesis import synthesize

ROOT = Path(__file__).resolve().parents[1]
PAPER_YAML = ROOT / "configs" / "paper.yaml"


@pytest.fixture(scope="session")
def paper_config():
    return load_config(PAPER_YAML)


@pytest.fixture(scope="session")
def paper_spec(paper_config):
    return DesignSpec.from_config(paper_config)


@pytest.fixture(scope="session")
def paper_result(paper_spec):
    return synthesize(paper_spec, "clarabel")
