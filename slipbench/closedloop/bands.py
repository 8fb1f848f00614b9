"""The figures' median and 5-95 % bands over Monte Carlo runs, exact or streamed in chunks.

A band is, at each plotted time, the 5th, 50th and 95th percentile over runs of one signal
(:data:`SIGNALS`).  At most :data:`MAX_POINTS` times are plotted (every ``stride``-th sample).

* :func:`exact_bands` takes the percentiles of traces that hold every run (numpy's linear
  method, NaN of stopped runs ignored).
* :class:`BandAccumulator` streams chunks of runs into fixed-bin histograms per signal and time
  (:data:`BINS` bins spanning the first chunk's range widened by half its span on each side,
  plus an under- and an overflow bin), so memory is O(times x bins), not O(runs x times).
  A percentile is numpy's linear interpolation between two order statistics, each placed inside
  its bin as if the bin's runs were evenly spread: within one bin width (``Bands.resolution``,
  ~0.4 % of the first chunk's range) of the exact one, except where an order statistic falls
  into an under/overflow bin (then the running min/max is used and ``Bands.clamped`` counts
  those).
"""

from __future__ import annotations

import os
import warnings
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "BINS",
    "MAX_POINTS",
    "QUANTILES",
    "SIGNALS",
    "BandAccumulator",
    "Bands",
    "Bins",
    "bins_of",
    "exact_bands",
    "histograms",
    "sorted_percentiles",
]

#: Band name -> (Traces attribute, column).  ``e_*`` have N + 1 samples, the inputs N.
SIGNALS: dict[str, tuple[str, int]] = {
    "e_x": ("e_true", 0),
    "e_y": ("e_true", 1),
    "e_theta": ("e_true", 2),
    "wheel_r": ("wheels", 0),
    "wheel_l": ("wheels", 1),
    "u_1": ("u", 0),
    "u_2": ("u", 1),
}
QUANTILES = (5.0, 50.0, 95.0)
MAX_POINTS = 1000
BINS = 512


@dataclass(frozen=True, eq=False)
class Bands:
    """Percentile bands of every signal of :data:`SIGNALS`.

    Attributes
    ----------
    t : dict of str to (M,) arrays
        Plotted times per signal [s].
    lo, med, hi : dict of str to (M,) arrays
        5th, 50th, 95th percentiles over runs (NaN where no run is left).
    runs : int
        Runs the bands are taken over.
    method : str
        ``"exact"`` or ``"binned"``.
    resolution : dict of str to float
        Largest bin width of a signal (0 for exact bands), in the signal's unit.
    clamped : int
        Percentiles (over signals, times, quantiles) read from an under/overflow bin.
    """

    t: dict[str, NDArray]
    lo: dict[str, NDArray]
    med: dict[str, NDArray]
    hi: dict[str, NDArray]
    runs: int
    method: str
    resolution: dict[str, float]
    clamped: int = 0


def _rows(traces, name: str) -> tuple[NDArray, NDArray]:
    """Sample indices plotted and the (M, n) values of one signal."""
    attr, col = SIGNALS[name]
    x = getattr(traces, attr)[..., col]
    stride = max(1, -(-x.shape[0] // MAX_POINTS))
    idx = np.arange(0, x.shape[0], stride)
    return idx, x if stride == 1 else x[idx]  # every sample: the view (the sort copies it)


def exact_bands(traces, sample_time: float) -> Bands:
    """Percentile bands of traces holding every run (axis 1); the signals on two threads
    when they are large (numpy sorts without the GIL)."""

    def one(name: str):
        idx, x = _rows(traces, name)
        with _quiet():
            if np.isnan(x).any():  # stopped runs are NaN after their stop
                return idx, np.nanpercentile(x, QUANTILES, axis=1)
            # the same numbers, an order of magnitude faster
            return idx, sorted_percentiles(np.sort(x, axis=1), QUANTILES)

    if traces.e_true.size < 300_000 or (os.cpu_count() or 1) < 2:
        done = [one(name) for name in SIGNALS]
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(2) as pool:
            done = list(pool.map(one, SIGNALS))
    t, lo, med, hi = {}, {}, {}, {}
    for name, (idx, q) in zip(SIGNALS, done, strict=True):
        t[name] = idx * sample_time
        lo[name], med[name], hi[name] = q
    zero = dict.fromkeys(SIGNALS, 0.0)
    return Bands(t, lo, med, hi, traces.runs, "exact", zero)


def sorted_percentiles(s: NDArray, q) -> NDArray:
    """``np.percentile(s, q, axis=1)`` (its default, linear method) of rows already sorted
    along axis 1 and without NaN, by the same arithmetic (the two order statistics around
    ``(n - 1) q / 100`` and numpy's two-sided interpolation), bit for bit; shape (len(q), M).

    A SIMD sort and two gathers instead of a selection per quantile: ~4x faster than
    ``np.percentile`` on (601, 1000) rows (tested equal, ties and infinities included).
    """
    n = s.shape[1]
    virtual = (n - 1) * np.true_divide(np.asarray(q, dtype=float), 100)
    below = np.floor(virtual)
    above = below + 1
    top = virtual >= n - 1  # numpy takes the last value twice (index -1) there
    below[top], above[top] = -1, -1
    below, above = below.astype(np.intp), above.astype(np.intp)
    gamma = (virtual - below)[:, None]
    a, b = s[:, below].T, s[:, above].T
    diff = b - a
    out = np.add(a, diff * gamma)
    np.subtract(b, diff * (1 - gamma), out=out, where=gamma >= 0.5)
    return out


@contextmanager
def _quiet():
    """No warnings for rows where every run has stopped (all NaN); errstate off too."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


@dataclass(frozen=True, eq=False)
class Bins:
    """Fixed bins of one signal: plotted sample indices (M,), first edge (M,), width (M,)."""

    idx: NDArray
    start: NDArray
    width: NDArray


def bins_of(first) -> dict[str, Bins]:
    """Bins spanning the range of the chunk ``first`` widened by half its span each side."""
    out = {}
    for name in SIGNALS:
        idx, x = _rows(first, name)
        with _quiet():
            mn, mx = np.nanmin(x, axis=1), np.nanmax(x, axis=1)
        mn = np.where(np.isfinite(mn), mn, 0.0)
        mx = np.where(np.isfinite(mx), mx, 0.0)
        span = np.maximum(mx - mn, 1e-9 * np.maximum(1.0, np.abs(mx)))
        out[name] = Bins(idx, mn - 0.5 * span, 2.0 * span / BINS)
    return out


def histograms(bins: dict[str, Bins], traces) -> dict[str, tuple[NDArray, NDArray, NDArray]]:
    """Per signal: counts (M, BINS + 2) (under/overflow first and last), min (M,), max (M,)
    of the runs of ``traces`` (what a worker returns for its chunk)."""
    out = {}
    for name, bn in bins.items():
        attr, col = SIGNALS[name]
        x = getattr(traces, attr)[..., col][bn.idx]
        finite = ~np.isnan(x)
        with np.errstate(invalid="ignore"):
            b = np.floor((x - bn.start[:, None]) / bn.width[:, None])
        b = np.clip(np.nan_to_num(b, nan=0.0), -1, BINS).astype(np.int64) + 1
        rows = np.broadcast_to(np.arange(x.shape[0])[:, None], x.shape)
        flat = (rows * (BINS + 2) + b)[finite]
        counts = np.bincount(flat, minlength=x.shape[0] * (BINS + 2)).reshape(x.shape[0], -1)
        with _quiet():
            out[name] = (counts, np.nanmin(x, axis=1), np.nanmax(x, axis=1))
    return out


class BandAccumulator:
    """Histogram bands streamed over chunks of runs; the first chunk fixes the bins.

    Parameters
    ----------
    first : Traces
        The first chunk (its range per signal and time fixes the bins; it is added too).
    sample_time : float
        T_m [s].
    """

    def __init__(self, first, sample_time: float) -> None:
        self.sample_time = float(sample_time)
        self.bins = bins_of(first)
        self.counts = {
            n: np.zeros((b.idx.size, BINS + 2), dtype=np.int64) for n, b in self.bins.items()
        }
        self.low = {n: np.full(b.idx.size, np.inf) for n, b in self.bins.items()}
        self.high = {n: np.full(b.idx.size, -np.inf) for n, b in self.bins.items()}
        self.runs = 0
        self.add(first)

    def add(self, traces) -> None:
        """Stream the runs of ``traces`` (a chunk) into the histograms."""
        self.merge(histograms(self.bins, traces), int(traces.e_true.shape[1]))

    def merge(self, parts: dict[str, tuple[NDArray, NDArray, NDArray]], runs: int) -> None:
        """Add a chunk's :func:`histograms` (e.g. from a Dask worker) of ``runs`` runs."""
        for name, (counts, low, high) in parts.items():
            self.counts[name] += counts
            self.low[name] = np.fmin(self.low[name], low)
            self.high[name] = np.fmax(self.high[name], high)
        self.runs += runs

    def _order_statistic(self, name: str, cum: NDArray, j: NDArray) -> tuple[NDArray, NDArray]:
        """Estimate of the j-th smallest value per row (0-based; the items of a bin spread
        evenly over it, so the error is below one bin width), and where it was clamped."""
        bn, counts = self.bins[name], self.counts[name]
        k = np.argmax(cum > j[:, None], axis=1)  # the bin holding it
        before = np.where(k > 0, np.take_along_axis(cum, np.maximum(k - 1, 0)[:, None], 1)[:, 0], 0)
        inside = np.maximum(np.take_along_axis(counts, k[:, None], 1)[:, 0], 1)
        value = bn.start + bn.width * (k - 1 + (j - before + 0.5) / inside)
        value = np.where(k == 0, self.low[name], value)
        value = np.where(k == BINS + 1, self.high[name], value)
        return value, (k == 0) | (k == BINS + 1)

    def bands(self) -> Bands:
        """The bands of every run added so far."""
        t, lo, med, hi, res = {}, {}, {}, {}, {}
        clamped = 0
        for name, bn in self.bins.items():
            counts = self.counts[name]
            total = counts.sum(axis=1)
            cum = np.cumsum(counts, axis=1)
            qs = []
            for q in QUANTILES:
                rank = q / 100.0 * np.maximum(total - 1, 0)  # numpy's linear position
                below = np.floor(rank)
                frac = rank - below
                v0, e0 = self._order_statistic(name, cum, below)
                v1, e1 = self._order_statistic(name, cum, np.minimum(below + 1, total - 1))
                clamped += int(np.count_nonzero((e0 | e1) & (total > 0)))
                with _quiet():  # rows without any run: inf - inf, masked here
                    qs.append(np.where(total > 0, v0 + frac * (v1 - v0), np.nan))
            t[name] = bn.idx * self.sample_time
            lo[name], med[name], hi[name] = qs
            res[name] = float(np.max(bn.width)) if bn.width.size else 0.0
        return Bands(t, lo, med, hi, self.runs, "binned", res, clamped)
