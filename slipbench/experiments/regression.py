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
metrics   ``|now - stored| <= 1e-6 |stored| + 1e-12``, or both NaN (e.g.
          ``ellipsoid_exit_fraction`` when no run started inside E(P))
========  ========================================================================

A metric the stored case does not have (added to the package after the case was stored) is
not compared, so adding a metric does not mean re-storing every case; ``--update`` stores it.
A stored metric the package no longer computes is a drift (``gone``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slipbench.config import Config, load_config
from slipbench.errors import ArtifactError, UsageError
from slipbench.experiments.compare import run_compare
from slipbench.experiments.gains import solve
from slipbench.experiments.prepare import Prepared, prepare
from slipbench.io import json_text, write_text

__all__ = [
    "DEFAULT_RUNS",
    "DEFAULT_STORE",
    "SCHEMA",
    "TOLERANCES",
    "CaseResult",
    "Drift",
    "compare_snapshots",
    "read_store",
    "run_cases",
    "snapshot",
]

SCHEMA = "slipbench.regression/1"
#: Where the stored cases live, relative to the repository root.
DEFAULT_STORE = Path("tests/regression")
#: Runs per case when a case is stored for the first time.
DEFAULT_RUNS = 5
TOLERANCES = {"mu": 1e-6, "P": 1e-5, "gains": 1e-4, "metrics": 1e-6}
_METRIC_ATOL = 1e-12
#: Wall-clock timings are not regressed.
EXCLUDED_METRICS = ("step_time_us",)


def snapshot(prep: Prepared, runs: int, seed: int, config_path: str) -> dict:
    """Solve, certify and simulate ``prep`` in memory; return the JSON-ready snapshot."""
    gains = solve(prep, slip_analysis=False)  # the snapshot holds no slip figures
    cmp = run_compare(prep, gains, runs, seed)
    metrics = {
        ctrl: {m: s.mean for m, s in table.items() if m not in EXCLUDED_METRICS}
        for ctrl, table in cmp.summaries.items()
    }
    return {
        "schema": SCHEMA,
        "case": prep.name,
        "config": config_path,
        "runs": runs,
        "seed": seed,
        "mu": gains.mu,
        "P": gains.P.tolist(),
        "gains": gains.gains.tolist(),
        "metrics": metrics,
    }


def read_store(path: Path) -> dict:
    """A stored case; an unreadable file or another schema is an :class:`ArtifactError`."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        msg = f"{path}: not a readable regression file ({exc})"
        raise ArtifactError(msg) from exc
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        msg = f"{path}: schema {data.get('schema') if isinstance(data, dict) else None!r}, "
        msg += f"expected {SCHEMA!r}"
        raise ArtifactError(msg)
    return data


@dataclass(frozen=True)
class CaseResult:
    """One regression case: what was stored (None for a new case), what it gives now, and
    every quantity that moved beyond its tolerance."""

    name: str
    config_path: Path
    stored: dict | None
    now: dict
    drifts: tuple[Drift, ...]


def run_cases(
    configs: Sequence[Path] | None,
    store: Path = DEFAULT_STORE,
    *,
    update: bool = False,
    runs: int = DEFAULT_RUNS,
) -> list[CaseResult]:
    """Run the regression cases: ``configs`` (each config loaded once), or every case in
    ``store``; with ``update`` the stored files are rewritten with the current results.

    Raises
    ------
    UsageError
        When a named case is not stored (and ``update`` is off), or the store is empty.
    """
    store = Path(store)
    cases: list[tuple[Path, Config, dict | None]] = []
    if configs:
        for cfg_path in configs:
            cfg = load_config(cfg_path)
            stored_path = store / f"{cfg.name}.json"
            if not stored_path.exists() and not update:
                msg = f"no stored case {stored_path} (run `slipbench regress --update {cfg_path}`)"
                raise UsageError(msg)
            cases.append(
                (Path(cfg_path), cfg, read_store(stored_path) if stored_path.exists() else None)
            )
    else:
        files = sorted(store.glob("*.json"))
        if not files:
            msg = f"no stored cases in {store}"
            raise UsageError(msg)
        for f in files:
            data = read_store(f)
            cases.append((Path(data["config"]), load_config(data["config"]), data))
    out = []
    for cfg_path, cfg, stored in cases:
        n_runs = int(stored["runs"]) if stored else runs
        seed = int(stored["seed"]) if stored else cfg.simulation.seed
        now = snapshot(prepare(cfg), n_runs, seed, cfg_path.as_posix())
        drifts = tuple(compare_snapshots(stored, now)) if stored else ()
        if update:
            write_text(store / f"{cfg.name}.json", json_text(now, indent=1) + "\n")
        out.append(CaseResult(cfg.name, cfg_path, stored, now, drifts))
    return out


@dataclass(frozen=True)
class Drift:
    """One quantity outside its tolerance (or present on one side only)."""

    case: str
    quantity: str
    stored: float
    now: float
    rel_change: float
    tolerance: float


#: A metric missing on one side (a stored null is a value: a non-finite one).
_ABSENT = object()


def _number(value: float | None) -> float:
    """A stored metric as a float: the store writes a non-finite one as null (JSON has no NaN)."""
    return float("nan") if value is None else float(value)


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
            s, n = s_tab.get(metric, _ABSENT), n_tab.get(metric, _ABSENT)
            name = f"{ctrl}.{metric}"
            if metric not in s_tab and ctrl in stored["metrics"]:
                continue  # a metric newer than the stored case: not regressed until stored
            if s is _ABSENT or n is _ABSENT:
                out.append(
                    Drift(
                        case,
                        f"{name} ({'new' if s is _ABSENT else 'gone'})",
                        np.nan if s is _ABSENT else _number(s),
                        np.nan if n is _ABSENT else _number(n),
                        np.inf,
                        tol,
                    )
                )
                continue
            s, n = _number(s), _number(n)
            if math.isnan(s) and math.isnan(n):
                continue
            if not abs(n - s) <= tol * abs(s) + _METRIC_ATOL:
                out.append(Drift(case, name, s, n, _rel(n, s), tol))
    return out
