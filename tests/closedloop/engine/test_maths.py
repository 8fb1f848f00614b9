"""Our branch-free sin, cos and log against libm, and the one source compiled against the
same source run by numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from slipbench.closedloop.engine import compiler, maths


@njit(cache=False)
def _libm(x, sin, cos):  # numba's np.sin on a scalar is a call to libm's sin
    for i in range(x.shape[0]):
        sin[i] = np.sin(x[i])
        cos[i] = np.cos(x[i])


def _ulps(ours, ref):
    finite = np.isfinite(ref)
    d = np.abs(ours[finite] - ref[finite])
    return np.max(d / np.spacing(np.abs(ref[finite])))


SPECIAL = np.array(
    [0.0, -0.0, 5e-324, -5e-324, 2.2e-308, -1e-310, 1e-300, 2.0**-27, -(2.0**-28), np.pi / 4,
     np.pi / 2, np.pi, 2 * np.pi, 1e5, -1e5, 355.0, 103993.0, np.nan, np.inf, -np.inf]
)  # fmt: skip


def _angles(n, seed=0):
    rng = np.random.default_rng(seed)
    k = n // 4
    return np.concatenate(
        [
            rng.uniform(-1e5, 1e5, k),
            rng.uniform(-4.0, 4.0, k),
            rng.standard_normal(k) * 10.0 ** rng.uniform(-30, 2, k),
            # near multiples of pi/2, where the reduction cancels most
            (rng.integers(-60000, 60000, n - 3 * k) * (np.pi / 2)) * (1 + rng.normal(0, 1e-15)),
            SPECIAL,
        ]
    )


def test_special_values_are_those_of_libm():
    s, c = maths.sin_cos_array(SPECIAL)
    for x, si, co in zip(SPECIAL, s, c, strict=True):
        if np.isfinite(x):
            assert abs(si - math.sin(x)) <= np.spacing(abs(math.sin(x))), x
            assert abs(co - math.cos(x)) <= np.spacing(abs(math.cos(x))), x
        else:
            assert np.isnan(si), x
            assert np.isnan(co), x
    tiny = np.abs(SPECIAL) < 2.0**-27
    np.testing.assert_array_equal(s[tiny], SPECIAL[tiny])  # +-0 and subnormals: sin x = x
    np.testing.assert_array_equal(np.signbit(s[tiny]), np.signbit(SPECIAL[tiny]))
    assert (c[tiny] == 1.0).all()


def test_beyond_the_reduction_limit_numpy_takes_over():
    x = np.array([2e6, -3.5e8, 1e300])
    s, c = maths.sin_cos_array(x)
    np.testing.assert_array_equal(s, np.sin(x))
    np.testing.assert_array_equal(c, np.cos(x))
    cs, cc = np.empty(3), np.empty(3)
    compiler.sin_cos_into(x, cs, cc)
    np.testing.assert_array_equal(cs, s)


def test_the_compiled_sin_cos_is_the_numpy_one_bit_for_bit_and_within_one_ulp():
    x = _angles(1_000_000, seed=1)
    s, c, ls, lc = (np.empty_like(x) for _ in range(4))
    compiler.sin_cos_into(x, s, c)
    _libm(x, ls, lc)
    assert max(_ulps(s, ls), _ulps(c, lc)) <= 1.0
    ns, nc = maths.sin_cos_array(x)
    nan = np.isnan(ns)  # NaN: any payload
    np.testing.assert_array_equal(np.isnan(s), nan)
    np.testing.assert_array_equal(s[~nan].view(np.int64), ns[~nan].view(np.int64))
    np.testing.assert_array_equal(c[~nan].view(np.int64), nc[~nan].view(np.int64))


@njit(cache=False)
def _log_compiled(u, out):
    for i in range(u.shape[0]):
        out[i] = maths.log_unit(u[i])


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_log_within_one_ulp_of_libm_on_the_unit_interval(engine):
    rng = np.random.default_rng(2)
    u = np.concatenate(
        [
            rng.uniform(0.0, 1.0, 1_000_000),
            2.0 ** -np.arange(0, 1022, dtype=float),
            1.0 - rng.uniform(0.0, 1e-9, 10_000),
            np.sqrt(0.5) * (1 + rng.normal(0, 1e-12, 1000)),
            2.0 - 1.0 - np.arange(1, 1000) * 2.0**-52,
            [np.finfo(float).tiny, 2.0**-52],
        ]
    )
    u = u[u > 0]
    if engine == "numpy":
        ours = maths.log_unit(u)
    else:
        ours = np.empty_like(u)
        _log_compiled(u, ours)
        np.testing.assert_array_equal(ours, maths.log_unit(u))
    ref = np.log(u)
    assert _ulps(ours, ref) <= 1.0
    assert (ours[u == 1.0] == 0.0).all()
