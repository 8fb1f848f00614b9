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
:mod:`slipbench.closedloop.engine.maths`.

So a run's numbers depend neither on how many runs there are, nor on the chunk or thread that
draws them, nor on the order; the compiled kernel computes them inside its loop and the numpy
loop draws them with :func:`normals`.  Both from one source: :func:`philox4x32`,
:func:`uniform_pair` and :func:`normal_pair` are written once, as the maths are (on arrays
here, on scalars when the kernel inlines them; see :mod:`~slipbench.closedloop.engine.maths`),
so the two engines' noise is the same bits (tests/closedloop/engine/test_noise.py).
"""

from __future__ import annotations

import operator

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.engine.inlined import inlined
from slipbench.closedloop.engine.maths import as_float, as_uint, log_unit, sin_cos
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

U = np.uint64
M0, M1 = U(0xD2511F53), U(0xCD9E8D57)  # Philox4x32 multipliers
W0, W1 = U(0x9E3779B9), U(0xBB67AE85)  # Weyl key increments (golden ratio, sqrt(3) - 1)
ROUNDS = 10
MASK32 = U(0xFFFFFFFF)
ONE_BITS = U(0x3FF0000000000000)  # the exponent of 1.0
SH32, SH20, SH12 = U(32), U(20), U(12)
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
    return seed & 0xFFFFFFFF, seed >> 32


@inlined
def philox4x32(c0, c1, c2, c3, k0, k1):
    """Philox4x32-10 of the counters (32-bit values: integer arrays of any dtype, broadcast, or
    uint64 scalars when compiled) under the key (k0, k1); four uint64 arrays of 32-bit
    words."""
    c0, c1, c2, c3 = as_uint(c0), as_uint(c1), as_uint(c2), as_uint(c3)
    k0, k1 = as_uint(k0), as_uint(k1)
    for r in range(ROUNDS):
        if r > 0:
            k0 = (k0 + W0) & MASK32
            k1 = (k1 + W1) & MASK32
        p0 = M0 * c0
        p1 = M1 * c2
        n0 = (p1 >> SH32) ^ c1 ^ k0
        n2 = (p0 >> SH32) ^ c3 ^ k1
        c0, c1, c2, c3 = n0, p1 & MASK32, n2, p0 & MASK32
    return c0, c1, c2, c3


@inlined
def uniform_pair(x0, x1):
    """The float in [1, 2) whose 52 mantissa bits are the top 52 of the 64 bits (x0, x1)."""
    return as_float(((x0 << SH20) | (x1 >> SH12)) | ONE_BITS)


@inlined
def normal_pair(k0, k1, run, sample, pair):
    """The normals of channels ``2 pair`` and ``2 pair + 1`` for runs and samples (broadcast
    integer arrays, runs < 2^64, samples < 2^32; uint64 scalars when compiled)."""
    run = as_uint(run)
    x0, x1, x2, x3 = philox4x32(sample, run & MASK32, run >> SH32, pair, k0, k1)
    u = 2.0 - uniform_pair(x0, x1)  # (0, 1], exact
    a = TWO_PI * (uniform_pair(x2, x3) - 1.5)  # [-pi, pi)
    r = np.sqrt(-2.0 * log_unit(u))
    s, c = sin_cos(a)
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
