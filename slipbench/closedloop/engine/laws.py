"""A controller as the compiled kernel sees it: a kind code, plain arrays, and a registered
kernel law (no numba here).

A controller the kernel can run lives in one file with both of its forms side by side
(Gymnasium's twins): its numpy law (the controller's ``__call__``) and its kernel law, a plain
Python function registered with :func:`kernel_law` and compiled by numba from that source
(:mod:`~slipbench.closedloop.engine.inlined`).  The controller's ``kernel_law()`` method hands
the kernel a :class:`KernelLaw` of that name (or None when the kernel cannot run that
instance: it then runs on the numpy loop).  The kind codes are the registry's
(:func:`kinds`: the names in sorted order), and the kernel's :func:`command` runs the law of
its argument's class, so this layer and the kernel name no controller.

**One compiled kernel per law** (issue 34).  Each registered law has a class of its own, a
subclass of :class:`KernelLaw` (:func:`law_class`; ``KernelLaw.of(name)`` builds one), so its
numba type names the law: the kernel is compiled for the laws it is called with, one
specialisation each, and compiled, :func:`command` *is* that law, inlined into the step
(no dispatch, and the law's loops see the rows' strides).  A first run compiles one law, not
every law of the registry.  :func:`dispatch_source` names each law and its kind code: it is
part of the compiled kernel's cache key, with the laws' files
(:func:`~slipbench.closedloop.engine.compiler.stamp`), so a law that is edited, added or
renumbered compiles the kernel again.

**What a kernel law is given.**  ``fn(law, V, m, b, r0, r1)``: its :class:`KernelLaw`, the
block's scratch ``V`` (rows x runs, structure of arrays: one row per quantity, one column per
run), the number ``m`` of runs in the block, the design's wheel base b [m] and the step's
reference wheel speeds (r0, r1) [m/s].  It reads rows :data:`E0` .. :data:`E2` (the measured
error (6)) and :data:`EST0`, :data:`EST1` (the slip estimates, clipped into the design box),
may use rows :data:`SCRATCH` .. ``SCRATCH + SCRATCH_ROWS - 1`` as it likes, and writes rows
:data:`O0` .. :data:`O3`: the wheel command (r, l) before saturation [m/s] and the virtual
inputs (u1, u2) of (8)(9).  Each loop over the runs ``j < m`` should be branch-free (selects),
so LLVM vectorises it.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.engine.inlined import inlined
from slipbench.closedloop.engine.maths import select

__all__ = [
    "E0",
    "E1",
    "E2",
    "EST0",
    "EST1",
    "O0",
    "O1",
    "O2",
    "O3",
    "PROVIDERS",
    "SCRATCH",
    "SCRATCH_ROWS",
    "KernelLaw",
    "body_command",
    "command",
    "dispatch_source",
    "implementation",
    "kernel_law",
    "kinds",
    "law_class",
    "load",
]

# The rows of the kernel's scratch V a law reads and writes (the kernel's own rows are around
# them, slipbench.closedloop.engine.kernel).
E0, E1, E2 = 19, 20, 21  # in: the measured error (6) [m, m, rad]
EST0, EST1 = 22, 23  # in: the slip estimates [-]
O0, O1, O2, O3 = 26, 27, 28, 29  # out: wheels (r, l) [m/s], virtual inputs (u1, u2)
SCRATCH = 30  # the law's own rows: SCRATCH .. SCRATCH + SCRATCH_ROWS - 1
SCRATCH_ROWS = 22

#: Packages whose every module is imported before the registry is read (:func:`load`): the
#: kind codes, the dispatch and the cache key must not depend on what a process imported.
PROVIDERS = ("slipbench.closedloop.controllers",)

_LAWS: dict[str, Callable] = {}
_LOADED: set[str] = set()


def kernel_law(name: str):
    """Decorator: register the function as the kernel law ``name`` (see the module's text),
    marked :func:`~slipbench.closedloop.engine.inlined.inlined` (compiled into the kernel's
    step); returns it unchanged."""

    def register(fn: Callable) -> Callable:
        if _LAWS.get(name, fn) is not fn:
            msg = f"kernel law {name!r} registered twice"
            raise RuntimeError(msg)
        _LAWS[name] = inlined(fn)
        return fn

    return register


def load() -> None:
    """Import every module of the :data:`PROVIDERS` packages (once), so that every kernel
    law is registered."""
    for package_name in PROVIDERS:
        if package_name in _LOADED:
            continue
        package = importlib.import_module(package_name)
        for info in pkgutil.iter_modules(package.__path__):
            importlib.import_module(f"{package_name}.{info.name}")
        _LOADED.add(package_name)


def kinds() -> dict[str, int]:
    """The kind code of every registered kernel law: its position in the sorted names."""
    load()
    return {name: code for code, name in enumerate(sorted(_LAWS))}


def command(law, V, m, b, r0, r1) -> None:
    """Rows O0..O3 of the block's runs under ``law``: the kernel law of ``law.kind`` (plain
    Python here; compiled, the law of ``law``'s class, :func:`implementation`, inlined)."""
    names = sorted(_LAWS)
    _LAWS[names[law.kind]](law, V, m, b, r0, r1)


def dispatch_source() -> str:
    """The registry as source (one branch per registered law, calling ``law_<code>``): what
    the cache key holds of the laws, their names and kind codes."""
    lines = ["def command(law, V, m, b, r0, r1):", "    kind = law.kind"]
    for name, code in kinds().items():
        lines.append(f"    {'if' if code == 0 else 'elif'} kind == {code}:  # {name}")
        lines.append(f"        law_{code}(law, V, m, b, r0, r1)")
    return "\n".join(lines) + "\n"


def implementation(cls: type) -> Callable | None:
    """The registered kernel law of the :class:`KernelLaw` subclass ``cls``
    (:func:`law_class`), None for another class: what the compiled :func:`command` of a law of
    that class runs."""
    return _LAWS.get(getattr(cls, "law", None))


@inlined
def body_command(V, j, v, omega, compensate, b, r0, r1):
    """Rows O0..O3 of run ``j`` for the body velocity (v, omega): the wheels (15)(16), divided
    by (1 - i_est) when ``compensate`` ([13]), and the virtual inputs (8)(9), the body
    velocity of the reference minus that of the command."""
    s0 = V[EST0, j]
    s1 = V[EST1, j]
    half = 0.5 * b * omega
    wr = v + half
    wl = v - half
    # selects, not branches (numba's inlining mislays a variable assigned in a branch): a
    # division by 1.0 is exact, so the wheels are as they were when not compensating
    wr = wr / select(compensate, 1.0 - s0, 1.0)
    wl = wl / select(compensate, 1.0 - s1, 1.0)
    ew0 = wr * (1.0 - s0)
    ew1 = wl * (1.0 - s1)
    V[O0, j] = wr
    V[O1, j] = wl
    V[O2, j] = 0.5 * (r0 + r1) - 0.5 * (ew0 + ew1)
    V[O3, j] = (r0 - r1) / b - (ew0 - ew1) / b


class KernelLaw(NamedTuple):
    """A controller as the compiled kernel sees it: a kind code and plain arrays (build it with
    :meth:`of`, which gives the law's own subclass, :func:`law_class`: one compiled
    specialisation per law), the same fields and types for every law; each kernel law reads
    the ones it needs.

    The kernel's argument, not a law one can call: a controller's ``kernel_law()`` describes
    itself with it (the numpy form being the controller itself,
    :class:`~slipbench.closedloop.controllers.base.Controller`; the compiled form its
    registered kernel law).

    Attributes
    ----------
    kind : int
        See :func:`kinds`.
    scalars : (4,) array
        The law's numbers (gains, flags, the sample time: its kernel law says which).
    flat : (16, 6) array
        Vertex gains, each (2, 3) flattened.
    lo, hi : (4,) arrays
        A box (the scheduling parameter's Gamma).
    origin, inverse, simplices : (n_t, 2), (n_t, 2, 2), (n_t, 3) int arrays
        A triangulation: each triangle's first point, the inverse of its edge matrix, and its
        three vertices.
    knots, coef : (M,), (4, M - 1, 6) arrays
        A cubic spline of six values (scipy's ``PPoly`` layout).
    """

    kind: int
    scalars: NDArray
    flat: NDArray
    lo: NDArray
    hi: NDArray
    origin: NDArray
    inverse: NDArray
    simplices: NDArray
    knots: NDArray
    coef: NDArray

    @classmethod
    def of(
        cls,
        name: str,
        *,
        scalars=(0.0, 0.0, 0.0, 0.0),
        flat=None,
        lo=None,
        hi=None,
        origin=None,
        inverse=None,
        simplices=None,
        knots=None,
        coef=None,
    ) -> KernelLaw:
        """The law of the registered kernel law ``name``; what is not given is zeros.  Every
        array is a fresh C-ordered float (``simplices``: int64) copy, so every controller gives
        the kernel the same argument types (one compiled specialisation per law)."""

        def arr(x, default_shape, dtype=float):
            if x is None:
                return np.zeros(default_shape, dtype=dtype)
            return np.array(x, dtype=dtype, order="C")

        return law_class(name)(
            int(kinds()[name]),
            arr(scalars, 4),
            arr(flat, (16, 6)),
            arr(lo, 4),
            arr(hi, 4),
            arr(origin, (1, 2)),
            arr(inverse, (1, 2, 2)),
            arr(simplices, (1, 3), np.int64),
            arr(knots, 2),
            arr(coef, (4, 1, 6)),
        )

    @classmethod
    def example(cls) -> KernelLaw:
        """A law of the first registered kind, all zeros (what a compile needs: the types)."""
        return cls.of(next(iter(kinds())))


_CLASSES: dict[str, type] = {}


def law_class(name: str) -> type:
    """The :class:`KernelLaw` subclass of the registered law ``name`` (made once, a global of
    this module, so that numba's cache index, which pickles the kernel's signature, finds it
    by name): its numba type names the law, so the kernel has one specialisation per law."""
    if name not in _LAWS:
        msg = f"no kernel law {name!r} (registered: {', '.join(sorted(_LAWS))})"
        raise KeyError(msg)
    if name not in _CLASSES:
        title = "KernelLaw_" + "".join(c if c.isalnum() else "_" for c in name)
        cls = type(title, (KernelLaw,), {"__slots__": (), "law": name, "__module__": __name__})
        globals()[title] = cls
        _CLASSES[name] = cls
    return _CLASSES[name]


def __getattr__(name: str) -> type:
    """The :func:`law_class` of a registered law by its class name (``KernelLaw_<law>``): what
    unpickling numba's cache index of the kernel asks for, in a process that has not built a
    law of that class yet."""
    if name.startswith("KernelLaw_"):
        load()
        for law in sorted(_LAWS):
            if law_class(law).__name__ == name:
                return _CLASSES[law]
    msg = f"module {__name__!r} has no attribute {name!r}"
    raise AttributeError(msg)
