"""sin, cos and log from + - * / and bit operations only, so a compiled loop can vectorise them;
written once for both engines.

pip's llvmlite has no vector maths library, so a loop that calls libm's ``sin`` runs one angle
at a time.  These are the fdlibm algorithms (FreeBSD ``k_sin.c``, ``k_cos.c``, ``e_log.c``)
written without branches: every case is computed and the answer selected.

**One source, two engines** (QuantEcon's way): each function here is plain arithmetic that
runs on float arrays in numpy (the numpy loop's noise) and on float scalars inside the
compiled kernel's loops, from the same lines.  The two things numpy and numba spell
differently are the primitives :func:`select` (``np.where``; an LLVM ``select`` when
compiled) and the reinterpretation of a float's bits, :func:`as_bits` and :func:`as_float`
(``ndarray.view``; an LLVM ``bitcast``).  The functions are marked
:func:`~slipbench.closedloop.engine.inlined.inlined`;
:func:`~slipbench.closedloop.engine.compiler.prepare` gives numba the primitives' compiled
forms and compiles every marked function from its source, so the two engines compute the same
operations in the same order (no fused multiply-add: ``fastmath`` is off) and agree bit for
bit (tests/closedloop/engine/test_maths.py).  This module imports no numba.

Accuracy (tests/closedloop/engine/test_maths.py, against libm): sin and cos within 1 ulp on
|x| <= 10^5, ``log`` within 1 ulp on (0, 1].

Range reduction: ``x = n pi/2 + y`` with pi/2 in four pieces, the first three of 33 bits so
``n * piece`` is exact for ``|n| < 2^20``, and the subtractions done as exact two-sums; valid
(and tested) for ``|x| <= REDUCE_LIMIT``.  Beyond it :func:`sin_cos_array` falls back to
numpy's ``sin`` / ``cos``; :func:`sin_cos` itself (what the compiled kernel inlines) has no
fallback (a robot's heading would have to turn 2.5 * 10^5 times) and loses accuracy there
gradually.  NaN and +-inf give NaN, +-0 and subnormals give ``sin x = x``, ``cos x = 1``, as
libm.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.engine.inlined import inlined

__all__ = [
    "REDUCE_LIMIT",
    "as_bits",
    "as_float",
    "as_uint",
    "clip",
    "log_unit",
    "rint",
    "select",
    "sin_cos",
    "sin_cos_array",
    "sinc",
]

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


#: 2^51: beyond it every float is an integer (:func:`rint` leaves it as it is).
INTEGRAL = 2251799813685248.0
PI = np.pi

U = np.uint64
SH32, SH20 = U(32), U(20)
MASK32, LOW20 = U(0xFFFFFFFF), U(0xFFFFF)


# -- the primitives: numpy's forms here, numba's in compiler.prepare --------------------------


def select(c, a, b):
    """``a`` where ``c``, else ``b`` (``np.where``; compiled: one LLVM ``select``)."""
    return np.where(c, a, b)


def as_bits(x):
    """The bits of the float64s ``x`` as uint64s."""
    return np.asarray(x, dtype=np.float64).view(np.uint64)


def as_float(bits):
    """The float64s whose bits are the uint64s ``bits``."""
    return np.asarray(bits, dtype=np.uint64).view(np.float64)


def as_uint(x):
    """``x`` (integers) as uint64s (``np.asarray``; compiled: a cast)."""
    return np.asarray(x, dtype=np.uint64)


# -- the maths, written once ------------------------------------------------------------------


@inlined
def sin_cos(x):
    """(sin x, cos x) for |x| <= :data:`REDUCE_LIMIT` (beyond: gradually less accurate),
    branch-free; ``x`` a float or a float array."""
    # x = n pi/2 + (y0 + y1), |y0| <= ~pi/4: n * PIO2_1 is exact, and Sterbenz; two-sums
    n = (x * INV_PIO2 + SHIFT) - SHIFT
    a = x - n * PIO2_1
    b = -(n * PIO2_2)
    s1 = a + b
    bb = s1 - a
    e1 = (a - (s1 - bb)) + (b - bb)
    b = -(n * PIO2_3)
    s2 = s1 + b
    bb = s2 - s1
    e2 = (s1 - (s2 - bb)) + (b - bb)
    tail = (e1 + e2) - n * PIO2_3T
    y0 = s2 + tail
    y1 = (s2 - y0) + tail
    # sin(y0 + y1) (k_sin.c, the tail always used) and cos(y0 + y1) (k_cos.c)
    z = y0 * y0
    w = z * z
    r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6)
    v = z * y0
    s = y0 - ((z * (0.5 * y1 - v * r) - y1) - v * S1)
    r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + (z * r - y0 * y1))
    # the quarter turn n mod 4: f in {-0.5, -0.25, 0, 0.25, 0.5}
    f = n * 0.25 - ((n * 0.25 + SHIFT) - SHIFT)
    swap = (f == 0.25) | (f == -0.25)
    neg_s = (f == 0.5) | (f == -0.5) | (f == -0.25)
    neg_c = (f == 0.5) | (f == -0.5) | (f == 0.25)
    sn = select(swap, c, s)
    cs = select(swap, s, c)
    sn = select(neg_s, -sn, sn)
    cs = select(neg_c, -cs, cs)
    small = abs(x) < TINY
    return select(small, x, sn), select(small, 1.0, cs)


def sin_cos_array(x: NDArray) -> tuple[NDArray, NDArray]:
    """(sin x, cos x) of a float array: :func:`sin_cos`, and numpy's beyond
    :data:`REDUCE_LIMIT`."""
    x = np.asarray(x, dtype=float)
    with np.errstate(invalid="ignore", over="ignore"):
        sin, cos = sin_cos(x)
    big = np.abs(x) > REDUCE_LIMIT
    if big.any():
        with np.errstate(invalid="ignore"):  # +-inf: NaN, as libm
            sin = np.where(big, np.sin(np.where(big, x, 0.0)), sin)
            cos = np.where(big, np.cos(np.where(big, x, 0.0)), cos)
    return sin, cos


@inlined
def log_unit(u):
    """log u for positive normal floats (e_log.c, branch-free; the generator's u in (0, 1])."""
    bits = as_bits(u)
    hx = bits >> SH32
    e = hx >> SH20
    hm = hx & LOW20
    i = (hm + U(0x95F64)) & U(0x100000)
    high = hm | (i ^ U(0x3FF00000))
    x = as_float((high << SH32) | (bits & MASK32))
    dk = (np.float64(e) + np.float64(i >> SH20)) - 1023.0
    f = x - 1.0
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (LG2 + w * (LG4 + w * LG6))
    t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)))
    r = t2 + t1
    hfsq = 0.5 * f * f
    near = (hm >= U(0x6147A)) & (hm <= U(0x6B851))
    a = dk * LN2_HI - ((hfsq - (s * (hfsq + r) + dk * LN2_LO)) - f)
    b = dk * LN2_HI - ((s * (f - r) - dk * LN2_LO) - f)
    return select(near, a, b)


@inlined
def clip(x, lo, hi):
    """``np.clip``, branch-free: NaN stays NaN."""
    t = select(x < lo, lo, x)
    return select(t > hi, hi, t)


@inlined
def rint(t):
    """``np.round`` (ties to even) for |t| < 2^51; larger |t|, inf and NaN unchanged."""
    r = (t + SHIFT) - SHIFT
    return select(abs(t) >= INTEGRAL, t, r)


@inlined
def sinc(x):
    """``np.sinc``: sin(pi x) / (pi x), with x = 0 replaced by 1e-20 (by :func:`sin_cos`)."""
    y = PI * select(x != 0.0, x, 1.0e-20)
    s, _ = sin_cos(y)
    return s / y
