"""The counter-based normals: Philox4x32-10's known answers, compiled == numpy, statistics,
and a run's numbers independent of how the runs are batched."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from scipy import stats

from slipbench.closedloop.engine import compiler, noise
from slipbench.closedloop.engine.noise import normals, philox4x32, seed_key

#: Random123's kat_vectors for philox4x32 10: counter (4 words), key (2 words) -> output.
KAT = [
    ((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
    ((0xFFFFFFFF,) * 4, (0xFFFFFFFF,) * 2, (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
    (
        (0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344),
        (0xA4093822, 0x299F31D0),
        (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1),
    ),
]


@njit(cache=False)
def _philox_compiled(c, k):
    u = np.uint64
    return noise.philox4x32(u(c[0]), u(c[1]), u(c[2]), u(c[3]), u(k[0]), u(k[1]))


@pytest.mark.parametrize(("counter", "key", "expected"), KAT)
def test_philox4x32_10_gives_the_published_known_answers(counter, key, expected):
    assert tuple(int(w) for w in philox4x32(*counter, *key)) == expected
    c = np.array(counter, dtype=np.uint64)
    k = np.array(key, dtype=np.uint64)
    assert tuple(int(w) for w in _philox_compiled(c, k)) == expected


def test_compiled_normals_are_the_numpy_ones_bit_for_bit():
    z = normals(12345, 40, 300, first=2**33 - 7)  # runs past 2^32: the counter's third word
    out = np.empty((40, 300, 7))
    k0, k1 = seed_key(12345)
    compiler.normals_into(np.uint64(k0), np.uint64(k1), 2**33 - 7, out)
    np.testing.assert_array_equal(out.transpose(1, 0, 2).view(np.int64), z.view(np.int64))


def test_a_runs_numbers_do_not_depend_on_batch_size_chunking_or_offset():
    steps = 2**16 + 3  # more than one run per 2^18-counter slab: slabs of 3 runs
    whole = normals(9, 5, steps)
    for i in range(5):
        np.testing.assert_array_equal(normals(9, 1, steps, first=i)[:, 0], whole[:, i])
    wide = normals(9, 300, 40)
    np.testing.assert_array_equal(normals(9, 100, 40, first=150), wide[:, 150:250])
    np.testing.assert_array_equal(normals(9, 300, 40, channels=5), wide[..., :5])
    assert not np.array_equal(normals(10, 5, 40), normals(9, 5, 40))
    big = 2**40 + 3  # the seed's high word is part of the key
    assert not np.array_equal(normals(big, 5, 40), normals(3, 5, 40))


def test_seeds_outside_64_bits_are_refused():
    with pytest.raises(ValueError, match="seed"):
        seed_key(-1)
    with pytest.raises(ValueError, match="seed"):
        seed_key(2**64)
    assert seed_key(2**64 - 1) == (2**32 - 1, 2**32 - 1)


@pytest.fixture(scope="module")
def sample():
    return normals(2024, 2000, 250)  # 500 000 per channel, 3.5 million in all


def test_the_normals_moments_and_ks_test(sample):
    z = sample.reshape(-1)
    n = z.size
    assert abs(z.mean()) < 5 / np.sqrt(n)
    assert abs(z.var() - 1.0) < 5 * np.sqrt(2.0 / n)
    assert abs(stats.skew(z)) < 5 * np.sqrt(6.0 / n)
    assert abs(stats.kurtosis(z)) < 5 * np.sqrt(24.0 / n)
    assert stats.kstest(z[:1_000_000], "norm").pvalue > 1e-3
    for c in range(7):  # each channel alone, even (cos) and odd (sin) of Box-Muller
        assert stats.kstest(sample[..., c].reshape(-1)[:200_000], "norm").pvalue > 1e-3
    assert np.abs(z).max() < 8.5  # 52-bit uniforms: |z| <= sqrt(-2 log 2^-52) = 8.49


def test_channels_runs_and_samples_are_uncorrelated(sample):
    steps, runs, ch = sample.shape
    bound = 5 / np.sqrt(steps * runs)  # 5 sigma of a correlation of independent normals
    r = np.corrcoef(sample.reshape(-1, ch).T)
    assert np.abs(r - np.eye(ch)).max() < bound
    # neighbouring runs (counter word 1), neighbouring samples (word 0), and a Box-Muller
    # pair's cos and sin squared (independent for Box-Muller, correlated if the angle were not
    # uniform)
    a, b = sample[:, :-1].reshape(-1), sample[:, 1:].reshape(-1)
    assert abs(np.corrcoef(a, b)[0, 1]) < 5 / np.sqrt(a.size)
    a, b = sample[:-1].reshape(-1), sample[1:].reshape(-1)
    assert abs(np.corrcoef(a, b)[0, 1]) < 5 / np.sqrt(a.size)
    sq = sample[..., :2].reshape(-1, 2) ** 2
    assert abs(np.corrcoef(sq.T)[0, 1]) < 5 / np.sqrt(sq.shape[0])


def test_uniform_bits_fill_the_mantissa_exactly():
    words = np.array([0, 0xFFFFFFFF], np.uint64)
    u = noise.uniform_pair(words, words)
    assert u[0] == 1.0
    assert u[1] == 2.0 - 2.0**-52
