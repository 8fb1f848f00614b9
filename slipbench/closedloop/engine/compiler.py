"""The compiled twins of :mod:`~slipbench.closedloop.engine.maths` and
:mod:`~slipbench.closedloop.engine.noise`: scalar numba functions, branch-free, that LLVM
inlines and vectorises inside a loop over runs.

Each is the numpy version operation for operation (no fused multiply-add: ``fastmath`` is
off), so the two give the same bits (tests/closedloop/engine/test_noise.py,
tests/closedloop/engine/test_maths.py).  Floats are reinterpreted as integers and back with two
LLVM ``bitcast`` intrinsics.  numba's cache checks this file only for changes of these
functions themselves; the kernel that inlines them is re-validated through its own cache
index, which records this module's functions among its dependencies.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import suppress
from pathlib import Path

import numpy as np


def cache_root() -> str:
    """The kernel's cache directory: ``NUMBA_CACHE_DIR`` when set and not blank, else
    ``slipbench/numba`` in the user's cache directory (so a read-only install works)."""
    value = os.environ.get("NUMBA_CACHE_DIR", "").strip()
    if value:
        return value
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or str(Path.home() / ".cache")
    return str(Path(base) / "slipbench" / "numba")


def cache_problem(root: str) -> str | None:
    """Why numba cannot cache this package's kernel in ``root`` (None: it can).

    numba's own test (``_CacheLocator.ensure_cache_path``) on the directory it would use: the
    subdirectory of ``root`` named for this source directory is created and a temporary file
    is written in it and removed.
    """
    path = root
    with suppress(Exception):  # numba's private naming; the root alone if it moved
        from numba.core.caching import _CacheLocator

        path = os.path.join(root, _CacheLocator.get_suitable_cache_subpath(__file__))
    try:
        os.makedirs(path, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError as exc:
        return why(exc)
    return None


def why(exc: BaseException) -> str:
    """``Type: message`` of ``exc`` in one short line (an OSError without its file name)."""
    text = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
    text = text.strip().splitlines()[0] if text.strip() else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _cache_dir() -> tuple[str, str | None]:
    """Set the kernel's cache directory (:func:`cache_root`); returns it and why it cannot be
    written (None: it can).

    It is put in the environment (for the processes slipbench starts) *and* in numba's own
    configuration: numba reads the variable once, when it is first imported, and a program
    (pytest, a notebook) that imported numba before slipbench would otherwise cache the
    kernel beside the package's sources while the CLI's processes cache it here -- two caches,
    two compiles.
    """
    value = cache_root()
    os.environ["NUMBA_CACHE_DIR"] = value
    from numba.core import config

    config.CACHE_DIR = value
    return value, cache_problem(value)


#: The cache directory numba uses in this process, and why it cannot be written (None: it
#: can).  When it cannot, :data:`CACHE` is False: the kernel's functions are decorated without
#: a disk cache (compiled in memory when they run), since numba's locator would otherwise
#: fall back to ``__pycache__`` beside these sources (or site-packages) and later runs would
#: load that copy.
CACHE_ROOT, CACHE_PROBLEM = _cache_dir()
CACHE = CACHE_PROBLEM is None
from llvmlite import ir  # noqa: E402 (the cache directory must be set first)
from numba import njit  # noqa: E402
from numba.core import types  # noqa: E402
from numba.extending import intrinsic  # noqa: E402

from slipbench.closedloop.engine import maths as vm  # noqa: E402
from slipbench.closedloop.engine import noise as cr  # noqa: E402
from slipbench.errors import KernelCacheError  # noqa: E402


def jit(**options):
    """``numba.njit`` as every function of the kernel is compiled: cached on disk when
    :data:`CACHE`, with the cache's load and save guarded (:func:`guard`)."""

    def decorate(fn):
        dispatcher = njit(cache=CACHE, **options)(fn)
        if CACHE:
            guard(dispatcher._cache)
        return dispatcher

    return decorate


#: Called as ``save_failed(path, exc)`` when a compiled function cannot be saved in its cache
#: ``path``; :mod:`~slipbench.closedloop.engine.policy` sets its note here before a kernel is
#: used (this module imports nothing of the policy: no import circle).  None: said nowhere.
save_failed = None


def guard(cache) -> None:
    """Make a damaged or full disk cache (numba's ``FunctionCache`` ``cache``) not stop a run.

    * Any exception out of numba's cache *load* (unpickling a truncated or garbage index or
      data file: ``UnpicklingError``, ``EOFError``, ``ValueError``, ``OSError``, ...; or
      rebuilding the machine code) becomes :class:`~slipbench.errors.KernelCacheError`
      naming the cache directory: the simulation then runs the numpy engine
      (:mod:`~slipbench.closedloop.engine.policy`).  Typing and lowering errors are raised
      by numba's compiler, not by the load, and stay what they are.
    * An exception out of the *save* after a compile (a full disk, a directory that became
      read-only) is said once (:data:`save_failed`, the policy's note) and
      dropped: numba has already added the compiled function, which runs from memory.  The
      function's index file is removed, since numba writes it before the data file and it
      could otherwise name a data file left by an older source version.
    """
    load, save = cache.load_overload, cache.save_overload

    def load_overload(sig, target_context):
        target_context.refresh()  # numba's first step (its registries), not the cache's
        try:
            return load(sig, target_context)
        except Exception as exc:
            raise unreadable(cache.cache_path, exc) from exc

    def save_overload(sig, data):
        try:
            save(sig, data)
        except Exception as exc:
            with suppress(OSError, AttributeError):
                os.unlink(cache._cache_file._index_path)
            if save_failed is not None:
                save_failed(cache.cache_path, exc)

    cache.load_overload = load_overload
    cache.save_overload = save_overload


def unreadable(path: str, exc: BaseException) -> KernelCacheError:
    """The error of a kernel cache in ``path`` that ``exc`` says cannot be read."""
    return KernelCacheError(f"the kernel cache in {path} cannot be read ({why(exc)})", path)


def compile_guarded(dispatcher, sig: tuple) -> None:
    """``dispatcher.compile(sig)``, raising the :class:`~slipbench.errors.KernelCacheError` of
    a damaged cache that a function it calls met while it was typed (numba wraps that in a
    ``TypingError``); any other error is raised as it is."""
    try:
        dispatcher.compile(sig)
    except KernelCacheError:
        raise
    except Exception as exc:
        seen, cause = set(), exc
        while cause is not None and id(cause) not in seen:
            if isinstance(cause, KernelCacheError):
                raise cause from exc
            seen.add(id(cause))
            cause = cause.__cause__ or cause.__context__
        raise


__all__ = [
    "CACHE",
    "CACHE_PROBLEM",
    "CACHE_ROOT",
    "cache_root",
    "compile_guarded",
    "jit",
    "log_unit",
    "normal_pair",
    "philox4x32",
    "sin_cos",
    "sin_cos_array",
]


@intrinsic
def as_float(typingctx, bits):
    """The float64 whose bits are the 64-bit integer ``bits``."""
    if not isinstance(bits, types.Integer) or bits.bitwidth != 64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(bits), codegen


@intrinsic
def as_bits(typingctx, x):
    """The bits of the float64 ``x`` as a uint64."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.uint64(x), codegen


U = np.uint64
SHIFT, INV_PIO2, TINY = vm.SHIFT, vm.INV_PIO2, vm.TINY
PIO2_1, PIO2_2, PIO2_3, PIO2_3T = vm.PIO2_1, vm.PIO2_2, vm.PIO2_3, vm.PIO2_3T
S1, S2, S3, S4, S5, S6 = vm.S1, vm.S2, vm.S3, vm.S4, vm.S5, vm.S6
C1, C2, C3, C4, C5, C6 = vm.C1, vm.C2, vm.C3, vm.C4, vm.C5, vm.C6
LN2_HI, LN2_LO = vm.LN2_HI, vm.LN2_LO
LG1, LG2, LG3, LG4, LG5, LG6, LG7 = vm.LG1, vm.LG2, vm.LG3, vm.LG4, vm.LG5, vm.LG6, vm.LG7
M0, M1, W0, W1, MASK32 = U(cr.M0), U(cr.M1), U(cr.W0), U(cr.W1), U(cr.MASK32)
SH32, SH20, SH12 = U(32), U(20), U(12)
ONE_BITS = U(cr.ONE_BITS)
TWO_PI = cr.TWO_PI
LIMIT = vm.REDUCE_LIMIT


@jit(inline="always")
def sin_cos(x):
    """(sin x, cos x), |x| <= REDUCE_LIMIT (beyond: gradually less accurate); maths.sin_cos."""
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
    z = y0 * y0
    w = z * z
    r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6)
    v = z * y0
    s = y0 - ((z * (0.5 * y1 - v * r) - y1) - v * S1)
    r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + (z * r - y0 * y1))
    f = n * 0.25 - ((n * 0.25 + SHIFT) - SHIFT)
    swap = (f == 0.25) | (f == -0.25)
    neg_s = (f == 0.5) | (f == -0.5) | (f == -0.25)
    neg_c = (f == 0.5) | (f == -0.5) | (f == 0.25)
    sn = c if swap else s
    cs = s if swap else c
    sn = -sn if neg_s else sn
    cs = -cs if neg_c else cs
    small = abs(x) < TINY
    return (x if small else sn), (1.0 if small else cs)


@jit()
def sin_cos_array(x, sin, cos):
    """sin_cos over an array into ``sin`` and ``cos``, with libm beyond REDUCE_LIMIT (what
    maths.sin_cos returns); the vectorised loop the tests time and check."""
    big = False
    for i in range(x.shape[0]):
        sin[i], cos[i] = sin_cos(x[i])
        big |= abs(x[i]) > LIMIT
    if big:
        for i in range(x.shape[0]):
            if abs(x[i]) > LIMIT:
                sin[i] = np.sin(x[i])
                cos[i] = np.cos(x[i])


@jit(inline="always")
def log_unit(u):
    """log u for positive normal u (maths.log_unit)."""
    bits = as_bits(u)
    hx = bits >> SH32
    e = hx >> SH20
    hm = hx & U(0xFFFFF)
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
    return a if near else b


@jit(inline="always")
def philox4x32(c0, c1, c2, c3, k0, k1):
    """Philox4x32-10 (noise.philox4x32) of uint64 words < 2^32."""
    for r in range(10):
        if r > 0:
            k0 = (k0 + W0) & MASK32
            k1 = (k1 + W1) & MASK32
        p0 = M0 * c0
        p1 = M1 * c2
        n0 = (p1 >> SH32) ^ c1 ^ k0
        n2 = (p0 >> SH32) ^ c3 ^ k1
        c0, c1, c2, c3 = n0, p1 & MASK32, n2, p0 & MASK32
    return c0, c1, c2, c3


@jit(inline="always")
def normal_pair(k0, k1, run, sample, pair):
    """The normals of channels 2 pair, 2 pair + 1 of (run, sample) (noise.normal_pair);
    k0, k1, run, sample and pair uint64."""
    x0, x1, x2, x3 = philox4x32(sample, run & MASK32, run >> SH32, pair, k0, k1)
    u = 2.0 - as_float(((x0 << SH20) | (x1 >> SH12)) | ONE_BITS)
    a = TWO_PI * (as_float(((x2 << SH20) | (x3 >> SH12)) | ONE_BITS) - 1.5)
    r = np.sqrt(-2.0 * log_unit(u))
    s, c = sin_cos(a)
    return r * c, r * s


@jit()
def normals_into(k0, k1, first, out):
    """noise.normals into ``out`` (runs, steps, channels), compiled (for the tests)."""
    for i in range(out.shape[0]):
        run = U(first + i)
        for k in range(out.shape[1]):
            for p in range((out.shape[2] + 1) // 2):
                a, b = normal_pair(k0, k1, run, U(k), U(p))
                out[i, k, 2 * p] = a
                if 2 * p + 1 < out.shape[2]:
                    out[i, k, 2 * p + 1] = b
