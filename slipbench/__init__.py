"""slipbench: design, certify and compare slip-aware trajectory-tracking controllers.

The public API (each name documented, with examples, in :mod:`slipbench.api`):

* :func:`load_config` -- a validated config from YAML (with ``--set``-style overrides);
* :func:`synthesize` -- solve the LMI problem (40) and certify: :class:`CertifiedGains`;
* :func:`load_gains` -- read and re-check a gain artefact;
* :func:`load_law` -- the deployed law from a ``slipbench export --format json`` file;
* :func:`compare` -- Monte Carlo closed loops of every controller: :class:`CompareResult`;
* :func:`simulate` -- the traces of one controller;
* :func:`score` -- the same metrics for a recorded run (a log in the ``trace.csv`` layout);
* :func:`sweep` -- a grid of designs, on Dask or serially: :class:`SweepResult`.

``import slipbench`` is cheap: the names load their modules on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "load_config": "slipbench.api",
    "synthesize": "slipbench.api",
    "load_gains": "slipbench.api",
    "load_law": "slipbench.export.lawdata",
    "compare": "slipbench.api",
    "simulate": "slipbench.api",
    "score": "slipbench.api",
    "sweep": "slipbench.api",
    "SweepResult": "slipbench.api",
    "CertifiedGains": "slipbench.design.gains",
    "CompareResult": "slipbench.experiments.compare",
    "Config": "slipbench.config.schema",
    "Law": "slipbench.design.law",
    "SlipbenchError": "slipbench.errors",
}

__all__ = [  # noqa: RUF022 (the order of the docstring)
    "__version__",
    "load_config",
    "synthesize",
    "load_gains",
    "load_law",
    "compare",
    "simulate",
    "score",
    "sweep",
    "SweepResult",
    "CertifiedGains",
    "CompareResult",
    "Config",
    "Law",
    "SlipbenchError",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        msg = f"module 'slipbench' has no attribute {name!r}"
        raise AttributeError(msg)
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
