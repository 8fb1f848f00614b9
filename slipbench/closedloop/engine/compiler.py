"""How the kernel is compiled and cached: numba's ``njit`` with a disk cache of slipbench's own.

**Compiling the one source.**  The maths, the noise and the kernel laws are plain Python,
marked :func:`~slipbench.closedloop.engine.inlined.inlined` (their modules import no numba).
:func:`prepare` hands each marked function to numba as ``numba.extending.register_jitable``
does (an overload whose implementation is the function itself), after importing every module
that registers a kernel law (:func:`~slipbench.closedloop.engine.laws.load`); the primitives
of :mod:`~slipbench.closedloop.engine.maths` get their compiled forms here: ``select`` an LLVM
``select``, ``as_bits`` / ``as_float`` an LLVM ``bitcast``, ``as_uint`` a cast.  The kernel's
``command`` is the kernel law of the law argument's class
(:func:`~slipbench.closedloop.engine.laws.implementation`), inlined: one specialisation per law.

**The disk cache** is slipbench's own directory (:data:`CACHE_ROOT`: ``NUMBA_CACHE_DIR`` when
set and not blank, else ``slipbench/numba`` in the user's cache directory, so a read-only
install works), read when this module is imported and handed to numba function by function
through a cache locator of this module: neither the environment nor numba's configuration is
changed, and a function is never cached beside the sources (``__pycache__``, numba's fallback
when a directory cannot be written).  Whether the directory can be written is found on first
use (:func:`problem`); when it cannot, nothing is loaded or saved (every function is compiled
in memory).

**The cache key** of every function compiled here is :func:`stamp`: the bytes of every
source the kernel is compiled from (the files of every function :func:`jit` compiled or that
is marked inlined, the kernel laws' modules among them, the files :func:`depends_on` names
for the constants it reads) and the registry's laws and kind codes.  numba's own stamp is the
function's file alone: a change of a law's module, of the maths, or a law registered or
renumbered would otherwise load a stale kernel.

**A damaged or full cache never stops a run** (:class:`KernelCache`): an exception out of a
*load* (unpickling a truncated or garbage index or data file: ``UnpicklingError``,
``EOFError``, ``ValueError``, ``OSError``, ...; or rebuilding the machine code) becomes
:class:`~slipbench.errors.KernelCacheError` naming the cache directory (the simulation then
runs the numpy engine, :mod:`~slipbench.closedloop.engine.policy`); typing and lowering
errors are raised by numba's compiler, not by the load, and stay what they are.  An exception
out of the *save* after a compile (a full disk, a directory that became read-only) is said
once (:data:`save_failed`, the policy's note) and dropped: numba has already added the
compiled function, which runs from memory.  The function's index file is removed, since numba
writes it before the data file and it could otherwise name a data file of an older source.
"""

from __future__ import annotations

import hashlib
import inspect
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import caching
from numba.extending import intrinsic, overload, register_jitable

from slipbench.closedloop.engine import inlined, laws, maths, noise
from slipbench.errors import KernelCacheError
from slipbench.io import deferred_sigint

__all__ = [
    "CACHE_ROOT",
    "KernelCache",
    "cache_problem",
    "cache_root",
    "compile_guarded",
    "compiled",
    "depends_on",
    "jit",
    "normals_into",
    "prepare",
    "problem",
    "sin_cos_into",
    "sources",
    "stamp",
]


def cache_root() -> str:
    """The kernel's cache directory: ``NUMBA_CACHE_DIR`` when set and not blank, else
    ``slipbench/numba`` in the user's cache directory (so a read-only install works)."""
    value = os.environ.get("NUMBA_CACHE_DIR", "").strip()
    if value:
        return value
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or str(Path.home() / ".cache")
    return str(Path(base) / "slipbench" / "numba")


#: The cache directory of this process (:func:`cache_root` when this module was imported).
CACHE_ROOT = cache_root()


def cache_problem(root: str) -> str | None:
    """Why the kernel cannot be cached in ``root`` (None: it can).

    numba's own test (``_CacheLocator.ensure_cache_path``) on the directory the kernel's
    functions use: the subdirectory of ``root`` named for this source directory is created
    and a temporary file is written in it and removed.
    """
    path = root
    with suppress(Exception):  # numba's private naming; the root alone if it moved
        path = os.path.join(root, caching._CacheLocator.get_suitable_cache_subpath(__file__))
    try:
        os.makedirs(path, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError as exc:
        return why(exc)
    return None


_PROBLEM: dict[str, str | None] = {}


def problem() -> str | None:
    """Why :data:`CACHE_ROOT` cannot be written (None: it can), found once per process, the
    first time it is asked."""
    if CACHE_ROOT not in _PROBLEM:
        _PROBLEM[CACHE_ROOT] = cache_problem(CACHE_ROOT)
    return _PROBLEM[CACHE_ROOT]


def why(exc: BaseException) -> str:
    """``Type: message`` of ``exc`` in one short line (an OSError without its file name)."""
    text = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
    text = text.strip().splitlines()[0] if text.strip() else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def unreadable(path: str, exc: BaseException) -> KernelCacheError:
    """The error of a kernel cache in ``path`` that ``exc`` says cannot be read."""
    return KernelCacheError(f"the kernel cache in {path} cannot be read ({why(exc)})", path)


# -- the cache key -----------------------------------------------------------------------------

_COMPILED: set[str] = set()  # the files of every function jit() compiled
_DEPENDS: set[str] = set()  # the files depends_on() named


def depends_on(*modules) -> None:
    """Count the source files of ``modules`` (whose constants compiled code reads) in the
    cache key."""
    _DEPENDS.update(inspect.getfile(m) for m in modules)


def sources() -> list[str]:
    """Every source file of the cache key (the kernel laws' modules imported first)."""
    laws.load()
    return sorted(_COMPILED | _DEPENDS | inlined.sources() | {laws.__file__, maths.__file__})


_HASHES: dict[tuple, bytes] = {}


def _file_hash(path: str) -> bytes:
    try:
        st = os.stat(path)
    except OSError:  # no file (a function made at run time, e.g. by exec): its name alone
        return path.encode()
    key = (path, st.st_mtime_ns, st.st_size)
    if key not in _HASHES:
        with open(path, "rb") as f:
            _HASHES[key] = hashlib.sha256(f.read()).digest()
    return _HASHES[key]


def stamp() -> str:
    """The cache key of every function compiled here: a hash of every file of
    :func:`sources` (its name and bytes) and of the registry
    (:func:`~slipbench.closedloop.engine.laws.dispatch_source` names each law and its kind
    code)."""
    h = hashlib.sha256()
    for path in sources():
        h.update(os.path.basename(path).encode())
        h.update(_file_hash(path))
    h.update(laws.dispatch_source().encode())
    return h.hexdigest()


class _Locator(caching._CacheLocator):
    """numba's cache files of one function in :data:`CACHE_ROOT` (no fallback elsewhere)."""

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = os.path.join(CACHE_ROOT, self.get_suitable_cache_subpath(py_file))

    def get_cache_path(self):
        return self._cache_path

    def get_source_stamp(self):
        return None  # the index reads stamp() each time (_Index)

    def get_disambiguator(self):
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        return cls(py_func, py_file)


class _Impl(caching.CompileResultCacheImpl):
    _locator_classes = (_Locator,)


class _Index(caching.IndexDataCacheFile):
    """numba's index and data files, stamped with :func:`stamp` (read when the index is)."""

    @property
    def _source_stamp(self):
        return stamp()

    @_source_stamp.setter
    def _source_stamp(self, value):
        pass


#: Called as ``save_failed(path, exc)`` when a compiled function cannot be saved in its cache
#: ``path``; :mod:`~slipbench.closedloop.engine.policy` sets its note here before a kernel is
#: used (this module imports nothing of the policy: no import circle).  None: said nowhere.
save_failed = None


@contextmanager
def _save_lock(directory: str) -> Iterator[None]:
    """Hold an exclusive lock on ``directory`` while a compiled function is saved there.

    numba's save reads the index, names a new entry's data file by the index's length and
    writes both back: two processes compiling into one cache at once (the background compile
    and a command, two test workers) could drop each other's index entry or write one data
    file twice.  Where ``fcntl`` is missing, nothing is locked."""
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    Path(directory).mkdir(parents=True, exist_ok=True)
    with open(Path(directory) / SAVE_LOCK_NAME, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


#: The lock file :func:`_save_lock` holds in a kernel cache directory.
SAVE_LOCK_NAME = ".save.lock"


class KernelCache(caching.FunctionCache):
    """numba's disk cache of one function, in :data:`CACHE_ROOT`, keyed on :func:`stamp`,
    its load and save guarded (see the module's text); nothing is loaded or saved when
    :func:`problem` says the directory cannot be written."""

    _impl_class = _Impl

    def __init__(self, py_func):
        super().__init__(py_func)
        self._cache_file = _Index(self._cache_path, self._impl.filename_base, None)

    @property
    def usable(self) -> bool:
        """Whether this cache reads and writes the disk (its directory can be written)."""
        return problem() is None

    def load_overload(self, sig, target_context):
        target_context.refresh()  # numba's first step (its registries), not the cache's
        if not self.usable:
            return None
        try:
            return self._load_overload(sig, target_context)
        except Exception as exc:
            raise unreadable(self.cache_path, exc) from exc

    def save_overload(self, sig, data):
        if not self.usable:
            return
        try:
            with _save_lock(self._cache_path):
                self._save_overload(sig, data)
        except Exception as exc:
            with suppress(OSError, AttributeError):
                os.unlink(self._cache_file._index_path)
            if save_failed is not None:
                save_failed(self.cache_path, exc)


#: numba's options of every function compiled here.  ``error_model="numpy"``: a float division
#: by zero gives inf or NaN as in numpy (the reference's own arithmetic) instead of a test and a
#: branch to a ``ZeroDivisionError`` before every division numba cannot prove non-zero; that
#: branch kept LLVM from vectorising the noise's and the arcs' loops (issue 34).
OPTIONS = {"error_model": "numpy"}
#: The options of a function compiled into its callers (a function marked
#: :func:`~slipbench.closedloop.engine.inlined.inlined`, the kernel's helpers): numba compiles
#: it once per signature and LLVM inlines it at every call (``alwaysinline``), so a loop that
#: calls it still vectorises.  numba's own inlining (``inline="always"``: the callee's IR copied
#: and typed again at every call site) made nine tenths of the kernel's compile (issue 34).
INLINE = {**OPTIONS, "forceinline": True}


def jit(**options):
    """``numba.njit`` as every function of the kernel is compiled (:data:`OPTIONS`, then
    ``options``): with a :class:`KernelCache` (its file counted in :func:`stamp`)."""

    def decorate(fn):
        dispatcher = njit(**{**OPTIONS, **options})(fn)
        dispatcher._cache = KernelCache(fn)
        _COMPILED.add(inspect.getfile(fn))
        return dispatcher

    return decorate


_JITTED: dict[Callable, object] = {}


def compiled(fn: Callable):
    """``fn`` (plain Python calling the marked functions) compiled by :func:`jit`, once per
    process (e.g. a kernel law's helper that tests and the benchmark call on arrays)."""
    if fn not in _JITTED:
        prepare()
        _JITTED[fn] = jit()(fn)
    return _JITTED[fn]


def compile_guarded(dispatcher, sig: tuple) -> None:
    """``dispatcher.compile(sig)`` after :func:`prepare`, raising the
    :class:`~slipbench.errors.KernelCacheError` of a damaged cache that a function it calls met
    while it was typed (numba wraps that in a ``TypingError``); any other error is raised as
    it is.  Ctrl-C and SIGTERM are held until the compile is done (numba's LLVM callbacks
    cannot raise: an interrupt inside one printed "Exception ignored ..." beside the one error
    line), then raise ``KeyboardInterrupt``."""
    prepare()
    try:
        with deferred_sigint():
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


# -- the one source, compiled --------------------------------------------------------------------


@intrinsic
def _select(typingctx, c, a, b):
    """``a if c else b`` as one LLVM ``select`` (both branches computed: no branch)."""
    ty = typingctx.unify_types(a, b)
    if ty is None:
        return None

    def codegen(context, builder, signature, args):
        cv = context.cast(builder, args[0], signature.args[0], types.boolean)
        av = context.cast(builder, args[1], signature.args[1], ty)
        bv = context.cast(builder, args[2], signature.args[2], ty)
        return builder.select(cv, av, bv)

    return ty(c, a, b), codegen


@intrinsic
def _as_float(typingctx, bits):
    """The float64 whose bits are the 64-bit integer ``bits``."""
    if not isinstance(bits, types.Integer) or bits.bitwidth != 64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(bits), codegen


@intrinsic
def _as_bits(typingctx, x):
    """The bits of the float64 ``x`` as a uint64."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.uint64(x), codegen


@overload(maths.select, jit_options=INLINE)
def _select_compiled(c, a, b):
    return lambda c, a, b: _select(c, a, b)


@overload(maths.as_float, jit_options=INLINE)
def _as_float_compiled(bits):
    return lambda bits: _as_float(bits)


@overload(maths.as_bits, jit_options=INLINE)
def _as_bits_compiled(x):
    return lambda x: _as_bits(x)


@overload(maths.as_uint, jit_options=INLINE)
def _as_uint_compiled(x):
    return lambda x: np.uint64(x)


@overload(laws.command, jit_options=INLINE)
def _command_compiled(law, V, m, b, r0, r1):
    # the law of law's class (laws.law_class): one kernel specialisation per law
    return laws.implementation(getattr(law, "instance_class", None))


_HANDED: set[Callable] = set()


def _hand_marked() -> None:
    for fn, inline in list(inlined.MARKED.items()):
        if fn not in _HANDED:
            register_jitable(**(INLINE if inline == "always" else OPTIONS))(fn)
            _HANDED.add(fn)


def prepare() -> None:
    """Hand numba every function marked inlined that it does not have yet, the kernel laws
    of every module :func:`~slipbench.closedloop.engine.laws.load` imports among them
    (idempotent; before a compile)."""
    laws.load()
    _hand_marked()


_hand_marked()  # the maths and the noise: what a compiled test loop calls


@jit()
def sin_cos_into(x, sin, cos):
    """:func:`~slipbench.closedloop.engine.maths.sin_cos` over an array into ``sin`` and
    ``cos``, with libm beyond REDUCE_LIMIT (what
    :func:`~slipbench.closedloop.engine.maths.sin_cos_array` returns); the vectorised loop the
    tests time and check."""
    big = False
    for i in range(x.shape[0]):
        sin[i], cos[i] = maths.sin_cos(x[i])
        big |= abs(x[i]) > maths.REDUCE_LIMIT
    if big:
        for i in range(x.shape[0]):
            if abs(x[i]) > maths.REDUCE_LIMIT:
                sin[i] = np.sin(x[i])
                cos[i] = np.cos(x[i])


@jit()
def normals_into(k0, k1, first, out):
    """:func:`~slipbench.closedloop.engine.noise.normals` into ``out`` (runs, steps,
    channels), compiled (for the tests)."""
    for i in range(out.shape[0]):
        run = np.uint64(first + i)
        for k in range(out.shape[1]):
            for p in range((out.shape[2] + 1) // 2):
                a, b = noise.normal_pair(k0, k1, run, np.uint64(k), np.uint64(p))
                out[i, k, 2 * p] = a
                if 2 * p + 1 < out.shape[2]:
                    out[i, k, 2 * p + 1] = b
