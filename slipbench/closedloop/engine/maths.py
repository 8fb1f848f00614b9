"""sin, cos and log from + - * / and bit operations only, so a compiled loop can vectorise them.

pip's llvmlite has no vector maths library, so a loop that calls libm's ``sin`` runs one angle
at a time.  These are the fdlibm algorithms (FreeBSD ``k_sin.c``, ``k_cos.c``, ``e_log.c``)
written without branches: every case is computed and the answer selected.  This module is the
numpy twin (vectorised over arrays, no numba); :mod:`slipbench.closedloop.engine.compiler` holds
the compiled one, operation for operation the same, so the two agree bit for bit (tested).

Accuracy (tests/closedloop/engine/test_maths.py, against libm): sin and cos within 1 ulp on
|x| <= 10^5, ``log`` within 1 ulp on (0, 1].

Range reduction: ``x = n pi/2 + y`` with pi/2 in four pieces, the first three of 33 bits so
``n * piece`` is exact for ``|n| < 2^20``, and the subtractions done as exact two-sums; valid
(and tested) for ``|x| <= REDUCE_LIMIT``.  Beyond it :func:`sin_cos` falls back to numpy's
``sin`` / ``cos``; the compiled kernel has no fallback (a robot's heading would have to turn
2.5 * 10^5 times) and loses accuracy there gradually.  NaN and +-inf give NaN, +-0 and
subnormals give ``sin x = x``, ``cos x = 1``, as libm.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["REDUCE_LIMIT", "log_unit", "sin_cos"]

#: Largest |x| the range reduction is exact for (|n| < 2^20 quarter turns), rounded down.
REDUCE_LIMIT = 1.0e6

#: 1.5 * 2^52: (t + SHIFT) - SHIFT rounds t to the nearest integer (ties to even), |t| < 2^51.
SHIFT = 6755399441055744.0
INV_PIO2 = 6.36619772367581382433e-01
# pi/2 = PIO2_1 + PIO2_2 + PIO2_3 + PIO2_3T (fdlibm's pieces; the first three have 33 bits)
PIO2_1 = 1.57079632673412561417e00
PIO2_2 = 6.07710050630396597660e-11
PIO2_3 = 2.02226624871116645580e-21
PIO2_3T = 8.47842766036889956997e-32
#: Below this |x|, sin x rounds to x and cos x to 1.
TINY = 2.0**-27

S1 = -1.66666666666666324348e-01
S2 = 8.33333333332248946124e-03
S3 = -1.98412698298579493134e-04
S4 = 2.75573137070700676789e-06
S5 = -2.50507602534068634195e-08
S6 = 1.58969099521155010221e-10
C1 = 4.16666666666666019037e-02
C2 = -1.38888888888741095749e-03
C3 = 2.48015872894767294178e-05
C4 = -2.75573143513906633035e-07
C5 = 2.08757232129817482790e-09
C6 = -1.13596475577881948265e-11

LN2_HI = 6.93147180369123816490e-01
LN2_LO = 1.90821492927058770002e-10
LG1 = 6.666666666666735130e-01
LG2 = 3.999999999940941908e-01
LG3 = 2.857142874366239149e-01
LG4 = 2.222219843214978396e-01
LG5 = 1.818357216161805012e-01
LG6 = 1.531383769920937332e-01
LG7 = 1.479819860511658591e-01


def _two_sum(a, b):
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def reduce(x):
    """``x = n pi/2 + (y0 + y1)``: returns (n, y0, y1) as floats, |y0| <= ~pi/4."""
    n = (x * INV_PIO2 + SHIFT) - SHIFT
    a = x - n * PIO2_1  # exact: n * PIO2_1 is, and Sterbenz
    s1, e1 = _two_sum(a, -(n * PIO2_2))
    s2, e2 = _two_sum(s1, -(n * PIO2_3))
    tail = (e1 + e2) - n * PIO2_3T
    y0 = s2 + tail
    return n, y0, (s2 - y0) + tail


def kernel_sin(x, y):
    """sin(x + y) for |x| <= ~pi/4, |y| < ulp(x) (k_sin.c, tail always used)."""
    z = x * x
    w = z * z
    r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6)
    v = z * x
    return x - ((z * (0.5 * y - v * r) - y) - v * S1)


def kernel_cos(x, y):
    """cos(x + y) for |x| <= ~pi/4 (k_cos.c)."""
    z = x * x
    w = z * z
    r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


def quadrant(n):
    """(swap, negate sin, negate cos) of the quarter turn ``n mod 4`` (n integral floats)."""
    f = n * 0.25 - ((n * 0.25 + SHIFT) - SHIFT)  # in {-0.5, -0.25, 0, 0.25, 0.5}
    swap = (f == 0.25) | (f == -0.25)
    neg_s = (f == 0.5) | (f == -0.5) | (f == -0.25)
    neg_c = (f == 0.5) | (f == -0.5) | (f == 0.25)
    return swap, neg_s, neg_c


def sin_cos(x: NDArray) -> tuple[NDArray, NDArray]:
    """(sin x, cos x) of a float array, branch-free (|x| > :data:`REDUCE_LIMIT`: numpy's)."""
    x = np.asarray(x, dtype=float)
    with np.errstate(invalid="ignore", over="ignore"):
        n, y0, y1 = reduce(x)
        s = kernel_sin(y0, y1)
        c = kernel_cos(y0, y1)
        swap, neg_s, neg_c = quadrant(n)
    sin = np.where(swap, c, s)
    cos = np.where(swap, s, c)
    sin = np.where(neg_s, -sin, sin)
    cos = np.where(neg_c, -cos, cos)
    small = np.abs(x) < TINY
    sin = np.where(small, x, sin)
    cos = np.where(small, 1.0, cos)
    big = np.abs(x) > REDUCE_LIMIT
    if big.any():
        with np.errstate(invalid="ignore"):  # +-inf: NaN, as libm
            sin = np.where(big, np.sin(np.where(big, x, 0.0)), sin)
            cos = np.where(big, np.cos(np.where(big, x, 0.0)), cos)
    return sin, cos


def log_unit(u: NDArray) -> NDArray:
    """log u for positive normal floats (e_log.c, branch-free; the generator's u in (0, 1])."""
    u = np.asarray(u, dtype=np.float64)
    bits = u.view(np.uint64)
    hx = bits >> np.uint64(32)
    e = hx >> np.uint64(20)
    hm = hx & np.uint64(0xFFFFF)
    i = (hm + np.uint64(0x95F64)) & np.uint64(0x100000)
    high = hm | (i ^ np.uint64(0x3FF00000))
    x = ((high << np.uint64(32)) | (bits & np.uint64(0xFFFFFFFF))).view(np.float64)
    dk = (e.astype(np.float64) + (i >> np.uint64(20)).astype(np.float64)) - 1023.0
    f = x - 1.0
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (LG2 + w * (LG4 + w * LG6))
    t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)))
    r = t2 + t1
    hfsq = 0.5 * f * f
    near = (hm >= np.uint64(0x6147A)) & (hm <= np.uint64(0x6B851))
    a = dk * LN2_HI - ((hfsq - (s * (hfsq + r) + dk * LN2_LO)) - f)
    b = dk * LN2_HI - ((s * (f - r) - dk * LN2_LO) - f)
    return np.where(near, a, b)
