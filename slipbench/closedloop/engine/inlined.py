"""Functions the compiled kernel inlines, marked here without importing numba.

A function marked :func:`inlined` is plain Python in a subset numba compiles (scalars, the
:mod:`~slipbench.closedloop.engine.maths` primitives, loops over arrays).  Numpy code may call
it as it is (the maths of :mod:`~slipbench.closedloop.engine.maths` and
:mod:`~slipbench.closedloop.engine.noise` run on whole arrays there); compiled code calls the
same source, compiled by numba, once :func:`~slipbench.closedloop.engine.compiler.prepare`
has handed every marked function to numba (an overload whose implementation is the function
itself, as ``numba.extending.register_jitable`` does).  So one source serves both engines
and a module that marks its functions (a controller's kernel law) does not import numba,
which costs ~1 s of start-up.

The source files of the marked functions are part of the compiled kernel's cache key
(:func:`sources`): numba checks only the kernel's own file.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import TypeVar

__all__ = ["MARKED", "inlined", "sources"]

F = TypeVar("F", bound=Callable)

#: Every marked function and how it is compiled into its callers (``"always"``: a function
#: of its own that LLVM inlines at every call, ``alwaysinline``; ``"never"``: a function of its
#: own, called), in the order they were marked.
MARKED: dict[Callable, str] = {}


def inlined(fn: F | None = None, *, inline: str = "always"):
    """Mark ``fn`` as compiled into the kernel (``@inlined`` or ``@inlined(inline="never")``);
    returns ``fn`` unchanged."""
    if inline not in ("always", "never"):
        msg = f"inline: expected 'always' or 'never'; found {inline!r}"
        raise ValueError(msg)

    def mark(f: F) -> F:
        MARKED[f] = inline
        return f

    return mark if fn is None else mark(fn)


def sources() -> set[str]:
    """The source files of every marked function."""
    return {inspect.getfile(fn) for fn in MARKED}
