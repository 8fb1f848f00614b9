"""slipbench: design, certify and compare slip-aware trajectory-tracking controllers.

The public API (each name documented, with examples, in :mod:`slipbench.api`):

* :func:`load_config` -- a validated config from YAML (with ``--set``-style overrides);
* :func:`prepare` -- validate an experiment once (config, spec, scenario, controllers);
* :func:`synthesize` -- solve the LMI problem (40) and certify: :class:`CertifiedGains`
  (``.slip_error_tolerated``, and ``.analyse(slip_error=...)``: a :class:`SlipAnalysis`);
* :func:`ensure_gains` -- reuse a valid gain artefact or synthesise and write it (``synth``);
* :func:`load_gains` -- read and re-check a gain artefact;
* :func:`advise` -- one-key config changes that make a failing design certify;
* :func:`export_law` -- the certified law as C99, ROS 2 parameters or JSON;
* :func:`load_law` -- the deployed law from a ``slipbench export --format json`` file;
* :func:`compare` -- Monte Carlo closed loops of every controller: :class:`CompareResult`;
* :func:`simulate` -- the traces of one controller;
* :func:`score` -- the same metrics for a recorded run: :class:`ScoreResult`;
* :func:`sweep` -- a grid of designs (:func:`parse_grid`), on Dask or serially:
  :class:`SweepResult`;
* :func:`margins` -- how much delay, motor lag, ramp and model error each controller survives:
  :class:`MarginsResult`;
* :class:`MonteCarlo`, :class:`Record`, :class:`Executor`, :class:`LogInput` -- the typed run
  requests of :func:`compare`, :func:`margins` and :func:`sweep` (runs and seed, what to keep,
  where to run, a recorded log), each checked once when it is made;
* :func:`write_report`, :func:`metrics_json` -- report.html and metrics.json of a result
  (also its ``.write(out_dir, report=command)`` and ``.to_json()``);
* :func:`regress`, :func:`bench` -- the stored regression cases, the benchmark;
* :func:`controller_names`, :func:`presets`, :func:`init_config` -- what can be run, and the
  commented configs of ``slipbench init``.

``import slipbench`` is cheap: the names load their modules on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: Names that live outside :mod:`slipbench.api`; every other name of ``__all__`` is the API's.
_ELSEWHERE = {
    "load_law": "slipbench.export.lawdata",
    "CertifiedGains": "slipbench.design.gains",
    "CompareResult": "slipbench.experiments.compare",
    "metrics_json": "slipbench.experiments.compare",
    "Config": "slipbench.config.schema",
    "Law": "slipbench.design.law",
    "SlipbenchError": "slipbench.errors",
}

__all__ = [  # noqa: RUF022 (the order of the docstring)
    "__version__",
    "load_config",
    "prepare",
    "synthesize",
    "ensure_gains",
    "load_gains",
    "advise",
    "export_law",
    "load_law",
    "compare",
    "simulate",
    "score",
    "sweep",
    "parse_grid",
    "margins",
    "MonteCarlo",
    "Record",
    "Executor",
    "LogInput",
    "write_report",
    "metrics_json",
    "regress",
    "bench",
    "controller_names",
    "presets",
    "init_config",
    "SweepResult",
    "MarginsResult",
    "ScoreResult",
    "ExportResult",
    "SlipAnalysis",
    "CertifiedGains",
    "CompareResult",
    "Config",
    "Law",
    "SlipbenchError",
]
_LAZY = {name: _ELSEWHERE.get(name, "slipbench.api") for name in __all__[1:]}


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
