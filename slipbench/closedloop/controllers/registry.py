"""The one place that knows which controllers exist.

A controller module registers itself with :func:`register` (name, parameter model, plot style,
whether it is slow, what it needs); the config's ``controllers`` section, the CLI's choices, the
report's colours and the benchmark all read this registry.  Every module of this package except
``base`` and ``registry`` is imported on first use, so adding a controller touches its own
module (and its test) only.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass

from pydantic import BaseModel

from slipbench.closedloop.controllers.base import Controller, LawContext
from slipbench.errors import UsageError

__all__ = ["ControllerEntry", "entries", "get", "names", "register"]

Factory = Callable[[BaseModel, LawContext], Controller]


@dataclass(frozen=True)
class ControllerEntry:
    """A registered controller.

    Attributes
    ----------
    name : str
        Key in the config's ``controllers`` section and in every table.
    factory : callable
        ``factory(params, context) -> Controller``.
    params : type of pydantic model
        The parameters the config may give (validated, frozen).
    rank : int
        Position in tables and figures (ascending).
    color, linestyle : str
        Matplotlib style of its curves.
    slow : bool
        Costs far more per step than the others (left out of default sweeps and benchmarks).
    needs_gains : bool
        Uses the synthesised vertex gains.
    reads_slip : bool
        Its command depends on the slip estimate (a slip-aware law: biased when the estimate
        is clipped into the design range, see :mod:`slipbench.experiments.slip_range`).
    summary : str
        One line for ``--help`` and the config description.
    """

    name: str
    factory: Factory
    params: type[BaseModel]
    rank: int
    color: str
    linestyle: str = "-"
    slow: bool = False
    needs_gains: bool = False
    summary: str = ""
    reads_slip: bool = False


_ENTRIES: dict[str, ControllerEntry] = {}
_LOADED = False


def register(
    name: str,
    *,
    params: type[BaseModel],
    rank: int,
    color: str,
    linestyle: str = "-",
    slow: bool = False,
    needs_gains: bool = False,
    summary: str = "",
    reads_slip: bool = False,
) -> Callable[[Factory], Factory]:
    """Decorator: register ``factory`` as the controller ``name``."""

    def wrap(factory: Factory) -> Factory:
        if name in _ENTRIES:
            msg = f"controller {name!r} registered twice"
            raise RuntimeError(msg)
        _ENTRIES[name] = ControllerEntry(
            name, factory, params, rank, color, linestyle, slow, needs_gains, summary, reads_slip
        )
        return factory

    return wrap


def _load() -> None:
    global _LOADED
    if _LOADED:
        return
    import slipbench.closedloop.controllers as package

    for info in pkgutil.iter_modules(package.__path__):
        if info.name not in ("base", "registry"):
            importlib.import_module(f"{package.__name__}.{info.name}")
    _LOADED = True


def entries() -> tuple[ControllerEntry, ...]:
    """Every registered controller, in table order."""
    _load()
    return tuple(sorted(_ENTRIES.values(), key=lambda e: (e.rank, e.name)))


def names() -> tuple[str, ...]:
    """Names of every registered controller, in table order."""
    return tuple(e.name for e in entries())


def get(name: str) -> ControllerEntry:
    """The entry of ``name``.

    Raises
    ------
    UsageError
        For an unknown name (the message lists the known ones).
    """
    _load()
    entry = _ENTRIES.get(name)
    if entry is None:
        msg = f"unknown controller {name!r}; expected one of {', '.join(names())}"
        raise UsageError(msg)
    return entry
