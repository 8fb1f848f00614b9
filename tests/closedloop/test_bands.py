"""Percentile bands: exact ones against numpy, binned (streamed) ones against exact."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from slipbench.closedloop import bands as B


def _traces(n: int, steps: int = 40, seed: int = 0, nan_after: int | None = None):
    rng = np.random.default_rng(seed)
    drift = np.linspace(0.0, 1.0, steps + 1)[:, None, None]
    e = drift + rng.standard_normal((steps + 1, n, 3)) * [0.1, 0.2, 0.05]
    wheels = 1.0 + rng.gamma(2.0, 0.1, (steps, n, 2))  # skewed
    u = rng.standard_normal((steps, n, 2))
    if nan_after is not None:  # run 0 stops
        e[nan_after:, 0] = np.nan
        wheels[nan_after:, 0] = np.nan
        u[nan_after:, 0] = np.nan
    return SimpleNamespace(e_true=e, wheels=wheels, u=u, steps=steps, runs=n)


def _cut(tr, a, b):
    return SimpleNamespace(
        e_true=tr.e_true[:, a:b], wheels=tr.wheels[:, a:b], u=tr.u[:, a:b], steps=tr.steps
    )


def test_exact_bands_are_numpys_percentiles_ignoring_stopped_runs():
    tr = _traces(50, nan_after=10)
    bands = B.exact_bands(tr, 0.1)
    x = tr.e_true[:, :, 1]
    assert_allclose(bands.med["e_y"], np.nanpercentile(x, 50, axis=1), rtol=0, atol=0)
    assert_allclose(bands.t["e_y"], np.arange(41) * 0.1, atol=1e-15)
    assert bands.t["u_1"].size == 40
    assert bands.method == "exact"


def test_binned_bands_stream_chunks_within_one_bin_width_of_the_exact_ones():
    tr = _traces(3000, seed=1)
    acc = B.BandAccumulator(_cut(tr, 0, 1000), 0.1)
    for a in (1000, 2000):
        acc.add(_cut(tr, a, a + 1000))
    got, exact = acc.bands(), B.exact_bands(tr, 0.1)
    assert got.runs == 3000
    assert got.method == "binned"
    for name, bn in acc.bins.items():
        for q in ("lo", "med", "hi"):
            err = np.abs(getattr(got, q)[name] - getattr(exact, q)[name])
            assert (err <= bn.width).all(), (name, q, float((err / bn.width).max()))
    assert got.clamped == 0


def test_merged_worker_histograms_equal_streaming_the_same_chunks():
    tr = _traces(900, seed=2)
    a = B.BandAccumulator(_cut(tr, 0, 300), 0.1)
    b = B.BandAccumulator(_cut(tr, 0, 300), 0.1)
    for start in (300, 600):
        a.add(_cut(tr, start, start + 300))
    for start in (600, 300):  # another order, as a cluster may return them
        b.merge(B.histograms(b.bins, _cut(tr, start, start + 300)), 300)
    for name in B.SIGNALS:
        assert_array_equal(a.counts[name], b.counts[name])
        assert_array_equal(a.bands().med[name], b.bands().med[name])


def test_values_beyond_the_first_chunks_range_are_counted_and_clamped():
    tr = _traces(200, seed=3)
    acc = B.BandAccumulator(_cut(tr, 0, 100), 0.1)
    later = _cut(tr, 100, 200)
    later.e_true = later.e_true + 100.0  # every later run far above the bins
    acc.add(later)
    got = acc.bands()
    assert got.clamped > 0
    # half the runs are in the overflow bin: the 95th percentile is read as the running max
    assert_array_equal(got.hi["e_x"], np.max(later.e_true[:, :, 0], axis=1))
    assert (got.lo["e_x"] < 50).all()


@pytest.mark.parametrize("stop", [0, 5])
def test_rows_where_every_run_stopped_are_nan(stop):
    tr = _traces(4, nan_after=None)
    tr.e_true[stop + 1 :] = np.nan
    exact = B.exact_bands(tr, 0.1)
    binned = B.BandAccumulator(tr, 0.1).bands()
    for bands in (exact, binned):
        assert np.isnan(bands.med["e_x"][stop + 1 :]).all()
        assert np.isfinite(bands.med["e_x"][: stop + 1]).all()


@pytest.mark.parametrize("n", [1, 2, 3, 20, 1000])
def test_sorted_percentiles_are_numpys_bit_for_bit(n):
    rng = np.random.default_rng(n)
    x = rng.standard_normal((61, n)) * 10.0 ** rng.integers(-6, 6, (61, n))
    x[1] = 0.25  # a row of ties
    x[2, ::2] = -0.0
    x[3, 0] = np.inf
    x[4, -1] = -np.inf
    x[5] = np.inf
    with B._quiet():
        got = B.sorted_percentiles(np.sort(x, axis=1), B.QUANTILES)
        want = np.percentile(x, B.QUANTILES, axis=1)
    assert_array_equal(got, want)
    assert_array_equal(np.signbit(got), np.signbit(want))


def test_exact_bands_without_nan_are_numpys_percentiles_bit_for_bit():
    tr = _traces(1000, steps=120)  # large enough for two threads
    assert tr.e_true.size >= 300_000
    bands = B.exact_bands(tr, 0.1)
    for name, (attr, col) in B.SIGNALS.items():
        want = np.percentile(getattr(tr, attr)[..., col], B.QUANTILES, axis=1)
        assert_array_equal(np.stack([bands.lo[name], bands.med[name], bands.hi[name]]), want)
