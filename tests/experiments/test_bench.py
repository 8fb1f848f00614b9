"""The benchmark's pure helpers (the benchmark itself runs in `make bench`, not here)."""

from __future__ import annotations

import numpy as np
import pytest

from slipbench.experiments.bench import _fit_exponent, spread


def test_spread():
    assert spread([3.0, 1.0, 2.0]).to_json() == {"median": 2.0, "min": 1.0, "max": 3.0, "n": 3}


@pytest.mark.parametrize("a", [0.5, 1.0, 2.0])
def test_fit_exponent_recovers_a_power_law(a):
    x = np.array([100, 300, 1000, 3000, 10000])
    assert _fit_exponent(x, 7.0 * x**a) == pytest.approx(a, abs=1e-12)
