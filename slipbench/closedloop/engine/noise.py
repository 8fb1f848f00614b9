"""Counter-based standard normals: each a pure function of (seed, run, sample, channel).

The generator is Philox4x32-10 (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3",
SC'11; the Random123 library's reference and known-answer vectors).  Why Philox4x32: it passes
BigCrush, needs no state (a counter in, 128 random bits out), and its only non-trivial
operation is a 32 x 32 -> 64-bit multiply, which x86 vector units do natively (``vpmuludq``),
so a compiled loop over runs computes several streams per instruction.  Threefry needs 64-bit
rotates (vectorised only with AVX-512) and more rounds for the same margin.

One call maps the counter ``(sample, run mod 2^32, run div 2^32, pair)`` under the key
``(seed mod 2^32, seed div 2^32)`` to four 32-bit words; words 0-1 give a uniform ``u`` in
(0, 1] and words 2-3 a uniform angle ``a`` in [-pi, pi), each with 52 random bits (the bits
are put in the mantissa of a float in [1, 2), no conversion rounds), and Box-Muller gives the
normals of channels ``2 pair`` and ``2 pair + 1``: ``sqrt(-2 log u) cos a`` and
``sqrt(-2 log u) sin a`` (the largest possible |z| is 8.49).  log, sin and cos are those of
:mod:`slipbench.closedloop.engine.maths`, written so that the compiled twin in
:mod:`slipbench.closedloop.engine.compiler` gives the same bits (tested).

So a run's numbers depend neither on how many runs there are, nor on the chunk or thread that
draws them, nor on the order; the compiled kernel computes them inside its loop and the numpy
loop draws them with :func:`normals`.
"""

from __future__ import annotations

import operator

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.engine import maths
from slipbench.errors import UsageError
from slipbench.io import quote

__all__ = [
    "M0",
    "M1",
    "SEED_EXPECTED",
    "W0",
    "W1",
    "check_seed",
    "normals",
    "philox4x32",
    "seed_key",
    "seed_problem",
    "uniform_pair",
]

M0, M1 = 0xD2511F53, 0xCD9E8D57  # Philox4x32 multipliers
W0, W1 = 0x9E3779B9, 0xBB67AE85  # Weyl key increments (golden ratio, sqrt(3) - 1)
ROUNDS = 10
MASK32 = 0xFFFFFFFF
ONE_BITS = 0x3FF0000000000000  # the exponent of 1.0
TWO_PI = 2.0 * np.pi


#: What a root seed must be: the two 32-bit words of the Philox key (:func:`seed_key`).
SEED_EXPECTED = "an integer in [0, 2^64)"


def seed_problem(seed: object) -> str | None:
    """None for a root seed (an integer, not a bool, in [0, 2^64)), else
    :data:`SEED_EXPECTED`: the one test of every seed (``--seed`` of every command, the API's
    ``seed`` arguments through :func:`check_seed`, ``simulation.seed`` through the config's
    validator), so each says the same."""
    if isinstance(seed, bool):
        return SEED_EXPECTED
    try:
        value = operator.index(seed)  # int and numpy integers; not floats, not strings
    except TypeError:
        return SEED_EXPECTED
    return None if 0 <= value < 2**64 else SEED_EXPECTED


def check_seed(seed: object, name: str = "seed") -> int:
    """``seed`` as an int, or ``UsageError`` "NAME: expected an integer in [0, 2^64); found
    SEED" (the config's form of the same refusal: ``simulation.seed: expected ...``)."""
    if (expected := seed_problem(seed)) is not None:
        msg = f"{name}: expected {expected}; found {quote(seed, 60)}"
        raise UsageError(msg)
    return operator.index(seed)  # type: ignore[call-overload]


def seed_key(seed: int) -> tuple[int, int]:
    """The Philox key (seed mod 2^32, seed div 2^32) of a root seed in [0, 2^64)."""
    seed = check_seed(seed)
    return seed & MASK32, seed >> 32


def philox4x32(c0, c1, c2, c3, k0: int, k1: int) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Philox4x32-10 of the counters (arrays of 32-bit values, any int dtype, broadcast) under
    the key (k0, k1); four uint64 arrays of 32-bit words."""
    u = np.uint64
    c0, c1, c2, c3 = (np.asarray(c, dtype=u) for c in (c0, c1, c2, c3))
    m0, m1, mask, sh = u(M0), u(M1), u(MASK32), u(32)
    k0, k1 = int(k0), int(k1)
    for r in range(ROUNDS):
        if r:
            k0 = (k0 + W0) & MASK32
            k1 = (k1 + W1) & MASK32
        p0 = m0 * c0
        p1 = m1 * c2
        c0, c1, c2, c3 = (p1 >> sh) ^ c1 ^ u(k0), p1 & mask, (p0 >> sh) ^ c3 ^ u(k1), p0 & mask
    return c0, c1, c2, c3


def uniform_pair(x0: NDArray, x1: NDArray) -> NDArray:
    """The float in [1, 2) whose 52 mantissa bits are the top 52 of the 64 bits (x0, x1)."""
    bits = (x0 << np.uint64(20)) | (x1 >> np.uint64(12))
    return (bits | np.uint64(ONE_BITS)).view(np.float64)


def normal_pair(k0: int, k1: int, run, sample, pair: int) -> tuple[NDArray, NDArray]:
    """The normals of channels ``2 pair`` and ``2 pair + 1`` for runs and samples (broadcast
    integer arrays, runs < 2^64, samples < 2^32)."""
    run = np.asarray(run, dtype=np.uint64)
    x0, x1, x2, x3 = philox4x32(sample, run & np.uint64(MASK32), run >> np.uint64(32), pair, k0, k1)
    u = 2.0 - uniform_pair(x0, x1)  # (0, 1], exact
    a = TWO_PI * (uniform_pair(x2, x3) - 1.5)  # [-pi, pi)
    r = np.sqrt(-2.0 * maths.log_unit(u))
    s, c = maths.sin_cos(a)
    return r * c, r * s


def normals(seed: int, runs: int, steps: int, first: int = 0, channels: int = 7) -> NDArray:
    """Standard normals of runs ``first .. first + runs - 1``, samples ``0 .. steps - 1`` and
    channels ``0 .. channels - 1``; shape (steps, runs, channels), a time-major view of
    run-major memory."""
    k0, k1 = seed_key(seed)
    out = np.empty((runs, steps, channels))
    per = max(1, (1 << 18) // max(steps, 1))  # runs per slab: ~2^18 counters at a time
    sample = np.arange(steps, dtype=np.uint64)[None, :]
    for lo in range(0, runs, per):
        hi = min(runs, lo + per)
        run = np.arange(first + lo, first + hi, dtype=np.uint64)[:, None]
        for pair in range((channels + 1) // 2):
            even, odd = normal_pair(k0, k1, run, sample, pair)
            out[lo:hi, :, 2 * pair] = even
            if 2 * pair + 1 < channels:
                out[lo:hi, :, 2 * pair + 1] = odd
    return out.transpose(1, 0, 2)
