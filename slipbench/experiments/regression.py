"""Regression against stored results: a fresh synth + fixed-seed compare, compared per quantity.

A *snapshot* of a case is μ, P, the vertex gains and the mean of every metric per controller
(timings excluded) from a fresh, in-memory synthesis and a compare with a fixed ``runs`` and
``seed``.  :func:`compare_snapshots` lists every quantity that moved more than its tolerance.

Tolerances (:data:`TOLERANCES`): solver outputs are looser than simulation metrics, which are
deterministic given the seed and the gains.

========  ========================================================================
quantity  passes when
========  ========================================================================
mu        ``|now - stored| <= 1e-6 |stored|``
P         ``max |now - stored| <= 1e-5 max |stored|`` (elementwise, scaled by the matrix)
gains     ``max |now - stored| <= 1e-4 max |stored|`` (the gains at vertices where (25) is
          not tight are not unique; interior-point solvers return a central one)
metrics   ``|now - stored| <= 1e-6 |stored| + 1e-12``
========  ========================================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slipbench.config.schema import Config
from slipbench.design.spec import DesignSpec
from slipbench.errors import DesignUncertified
from slipbench.experiments.compare import run_compare

__all__ = ["SCHEMA", "TOLERANCES", "Drift", "compare_snapshots", "snapshot"]

SCHEMA = "slipbench.regression/1"
TOLERANCES = {"mu": 1e-6, "P": 1e-5, "gains": 1e-4, "metrics": 1e-6}
_METRIC_ATOL = 1e-12
#: Wall-clock timings are not regressed.
EXCLUDED_METRICS = ("step_time_us",)


def snapshot(config: Config, runs: int, seed: int, config_path: str) -> dict:
    """Solve, certify and simulate ``config``; return the JSON-ready snapshot."""
    from slipbench.design.synthesis import synthesize  # cvxpy is imported only when solving

    spec = DesignSpec.from_config(config)
    result = synthesize(spec, config.design.solver)
    if not result.certificate.passed:
        msg = f"{config.name}: design fails the certificate: {result.certificate.failures[0]}"
        raise DesignUncertified(msg)
    controllers = config.controllers.enabled()
    cmp = run_compare(config, spec, result, controllers, runs, seed)
    metrics = {
        ctrl: {m: s.mean for m, s in table.items() if m not in EXCLUDED_METRICS}
        for ctrl, table in cmp.summaries.items()
    }
    return {
        "schema": SCHEMA,
        "case": config.name,
        "config": config_path,
        "runs": runs,
        "seed": seed,
        "mu": result.mu,
        "P": result.P.tolist(),
        "gains": result.gains.tolist(),
        "metrics": metrics,
    }


@dataclass(frozen=True)
class Drift:
    """One quantity outside its tolerance (or present on one side only)."""

    case: str
    quantity: str
    stored: float
    now: float
    rel_change: float
    tolerance: float


def _rel(now: float, stored: float) -> float:
    if now == stored:
        return 0.0
    return abs(now - stored) / abs(stored) if stored != 0 else float("inf")


def _array_drift(case: str, name: str, stored, now, tol: float) -> list[Drift]:
    s, n = np.asarray(stored, dtype=float), np.asarray(now, dtype=float)
    if s.shape != n.shape:
        return [Drift(case, f"{name} shape {s.shape} -> {n.shape}", np.nan, np.nan, np.inf, tol)]
    scale = float(np.abs(s).max()) or 1.0
    dev = np.abs(n - s) / scale
    if not dev.max() > tol and np.isfinite(n).all():
        return []
    idx = np.unravel_index(int(np.nanargmax(np.where(np.isfinite(dev), dev, np.inf))), s.shape)
    where = ",".join(str(i) for i in idx)
    return [
        Drift(
            case,
            f"{name}[{where}] (scaled by max|{name}|)",
            float(s[idx]),
            float(n[idx]),
            float(dev[idx]),
            tol,
        )
    ]


def compare_snapshots(stored: dict, now: dict) -> list[Drift]:
    """Every quantity of ``now`` that differs from ``stored`` by more than its tolerance."""
    case = str(stored.get("case", now.get("case")))
    out: list[Drift] = []
    tol = TOLERANCES["mu"]
    if not abs(now["mu"] - stored["mu"]) <= tol * abs(stored["mu"]):
        out.append(Drift(case, "mu", stored["mu"], now["mu"], _rel(now["mu"], stored["mu"]), tol))
    out += _array_drift(case, "P", stored["P"], now["P"], TOLERANCES["P"])
    out += _array_drift(case, "gains", stored["gains"], now["gains"], TOLERANCES["gains"])
    tol = TOLERANCES["metrics"]
    ctrls = sorted(set(stored["metrics"]) | set(now["metrics"]))
    for ctrl in ctrls:
        s_tab, n_tab = stored["metrics"].get(ctrl, {}), now["metrics"].get(ctrl, {})
        for metric in sorted(set(s_tab) | set(n_tab)):
            s, n = s_tab.get(metric), n_tab.get(metric)
            name = f"{ctrl}.{metric}"
            if s is None or n is None:
                out.append(
                    Drift(
                        case,
                        f"{name} ({'new' if s is None else 'gone'})",
                        np.nan if s is None else s,
                        np.nan if n is None else n,
                        np.inf,
                        tol,
                    )
                )
                continue
            if not abs(n - s) <= tol * abs(s) + _METRIC_ATOL:
                out.append(Drift(case, name, s, n, _rel(n, s), tol))
    return out
