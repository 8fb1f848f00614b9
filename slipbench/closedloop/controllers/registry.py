"""The one place that knows which controllers exist.

A controller module registers itself with :func:`register` (name, parameter model, table
order, whether it is slow, what it needs, which certificate covers it, which of the paper's
laws it is); the config's ``controllers`` section, the CLI's choices, the benchmark and every
generic layer that needs a particular role (the unscheduled design, the law the ellipsoid
figure shows, the paper's claims, the tuning study's designs and baselines) read this registry,
never a controller's name.  Plot styles are the report's (:mod:`slipbench.report.styles`).
Every module of this package except ``base`` and ``registry`` is imported on first use, so
adding a controller touches its own module (and its test) only.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass

from pydantic import BaseModel

from slipbench.closedloop.controllers.base import Controller, ControllerContext
from slipbench.errors import UsageError

__all__ = ["ControllerEntry", "entries", "get", "names", "register"]

Factory = Callable[[BaseModel, ControllerContext], Controller]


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
    slow : bool
        Costs far more per step than the others (left out of default sweeps and benchmarks).
    needs_gains : bool
        Uses the synthesised vertex gains.
    reads_slip : bool
        Its command depends on the slip estimate (a slip-aware law: biased when the estimate
        is clipped into the design range, see :mod:`slipbench.experiments.slip_range`).
    summary : str
        One line for ``--help`` and the config description.
    certified : {"", "scheduled", "unscheduled"}
        The certificate that covers its closed loop: ``"scheduled"``, the design's vertex gains
        with the multilinear weights the certificate checks (what P and mu bound: the ellipsoid
        figure shows its run, and the paper's claims are about it); ``"unscheduled"``, the one
        gain of the unscheduled problem, certified by its own certificate (it needs that
        design: left out when the artefact has none, solved for every sweep point, its own mu
        in the tables); ``""``, none.  The certified ones are the designs the tuning study
        varies.
    reference : str
        The paper's reference whose law it is (``"[8]"``, ``"[13]"``), the baselines the paper's
        claims compare against; ``""`` for the others.
    """

    name: str
    factory: Factory
    params: type[BaseModel]
    rank: int
    slow: bool = False
    needs_gains: bool = False
    summary: str = ""
    reads_slip: bool = False
    certified: str = ""
    reference: str = ""


#: The values of :attr:`ControllerEntry.certified`.
_CERTIFICATES = ("", "scheduled", "unscheduled")
_ENTRIES: dict[str, ControllerEntry] = {}
_LOADED = False


def register(
    name: str,
    *,
    params: type[BaseModel],
    rank: int,
    slow: bool = False,
    needs_gains: bool = False,
    summary: str = "",
    reads_slip: bool = False,
    certified: str = "",
    reference: str = "",
) -> Callable[[Factory], Factory]:
    """Decorator: register ``factory`` as the controller ``name`` (the keywords as the
    attributes of :class:`ControllerEntry`)."""

    def wrap(factory: Factory) -> Factory:
        if name in _ENTRIES:
            msg = f"controller {name!r} registered twice"
            raise RuntimeError(msg)
        if certified not in _CERTIFICATES:
            msg = f"controller {name!r}: certified={certified!r}, expected one of {_CERTIFICATES}"
            raise RuntimeError(msg)
        _ENTRIES[name] = ControllerEntry(
            name,
            factory,
            params,
            rank,
            slow,
            needs_gains,
            summary,
            reads_slip,
            certified,
            reference,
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


def names(**where: object) -> tuple[str, ...]:
    """Names of every registered controller, in table order; with ``where``, of those whose
    attributes equal the given values (``names(certified="unscheduled")``,
    ``names(reference="[8]")``)."""
    return tuple(e.name for e in entries() if all(getattr(e, k) == v for k, v in where.items()))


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
