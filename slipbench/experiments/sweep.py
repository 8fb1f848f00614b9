"""Design-space sweeps: a grid of configs, each synthesised, certified and optionally compared.

Pure parts (no files, no printing): parsing grid axes, expanding the cartesian product into
configs, evaluating one point (:func:`evaluate_point`, the function a Dask worker runs), the
cache key of a point, and the rows of ``sweep.csv``.  The executor, the cache files and the
figures are in :mod:`slipbench.experiments.sweep_run`.

A point's status is one of ``certified``, ``refused`` (the design is meaningless; the reason
names the numbers), ``infeasible`` (problem (40) has no solution; the reason names the
constraint group), ``solver_failed`` (crash or a status other than optimal) or ``uncertified``
(the solver's answer fails the certificate).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from slipbench import __version__
from slipbench.config.schema import Config, apply_overrides, parse_config
from slipbench.errors import ConfigError, DesignInfeasible, DesignRefused, SolverFailed

__all__ = [
    "TIMING_COLUMNS",
    "Axis",
    "cache_key",
    "evaluate_point",
    "grid_points",
    "parse_axis",
    "parse_grid_file",
    "point_configs",
    "rows_to_csv",
]

POINT_SCHEMA = "slipbench.sweep-point/1"
CERT_COLUMNS = (
    "lyapunov_vertex_max_eig",
    "lyapunov_interior_max_eig",
    "spectral_radius_max",
    "input_margin_min",
    "state_margin_min",
    "performance_max_level",
)
#: Columns that hold wall-clock timings (they differ between runs and executors).
TIMING_COLUMNS = ("compile_s", "solve_s", "certificate_s", "total_s", "point_s")


@dataclass(frozen=True)
class Axis:
    """One grid axis: a dotted config key (integers index lists) and its values."""

    key: str
    values: tuple

    def label(self, value: Any) -> str:
        return json.dumps(value) if isinstance(value, list | tuple | dict) else repr(value)


def _range(text: str, where: str) -> list[float] | None:
    parts = text.split(":")
    if len(parts) != 3:
        return None
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        return None
    if not all(math.isfinite(v) for v in (start, stop, step)) or step <= 0 or stop < start:
        msg = f"{where}: expected start:stop:step with step > 0 and stop >= start, found {text!r}"
        raise ConfigError(msg)
    n = math.floor((stop - start) / step + 1e-9) + 1
    if n > 100_000:
        msg = f"{where}: {n} values is too many for one axis"
        raise ConfigError(msg)
    return [float(np.round(start + i * step, 12)) for i in range(n)]


def parse_axis(text: str) -> Axis:
    """``key=start:stop:step`` (stop included) or ``key=v1,v2,...`` (values parsed as YAML).

    ``design.slip.1=0.2:0.45:0.05`` gives 0.2, 0.25, ..., 0.45;
    ``design.R=[1,1],[10,10]`` gives two lists.
    """
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    where = f"--grid {text!r}"
    if not sep or not key or not raw:
        msg = f"{where}: expected dotted.key=start:stop:step or dotted.key=v1,v2,..."
        raise ConfigError(msg)
    values = _range(raw, where)
    if values is None:
        try:
            values = yaml.safe_load(f"[{raw}]")
        except yaml.YAMLError as exc:
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            msg = f"{where}: values are not valid YAML: {problem}"
            raise ConfigError(msg) from exc
    return _axis(key, values, where)


def _axis(key: str, values: Sequence, where: str) -> Axis:
    if not isinstance(values, list) or not values:
        msg = f"{where}: expected at least one value"
        raise ConfigError(msg)
    return Axis(key, tuple(values))


def parse_grid_file(data: Mapping[str, Any], source: str) -> list[Axis]:
    """Axes from a mapping ``{grid: {key: "start:stop:step" | [values]}}``."""
    grid = data.get("grid") if isinstance(data, Mapping) else None
    extra = sorted(set(data) - {"grid"}) if isinstance(data, Mapping) else []
    if not isinstance(grid, Mapping) or not grid or extra:
        msg = f"{source}: expected a mapping with one key 'grid' of key: values pairs"
        raise ConfigError(msg)
    axes = []
    for key, spec in grid.items():
        where = f"{source}: grid.{key}"
        if isinstance(spec, str):
            values = _range(spec, where)
            if values is None:
                msg = f"{where}: expected start:stop:step or a list, found {spec!r}"
                raise ConfigError(msg)
        else:
            values = spec
        axes.append(_axis(str(key), values, where))
    return axes


def grid_points(axes: Sequence[Axis]) -> list[tuple]:
    """The cartesian product of the axes' values, first axis slowest."""
    return list(itertools.product(*(a.values for a in axes)))


def point_configs(
    base: Mapping[str, Any], axes: Sequence[Axis], overrides: Sequence[str] = ()
) -> list[Config]:
    """Validated configs of every grid point (a malformed point is a :class:`ConfigError`)."""
    base = apply_overrides(base, overrides)
    configs = []
    for values in grid_points(axes):
        sets = [f"{a.key}={json.dumps(v)}" for a, v in zip(axes, values, strict=True)]
        where = ", ".join(f"{a.key}={a.label(v)}" for a, v in zip(axes, values, strict=True))
        try:
            configs.append(parse_config(apply_overrides(base, sets), f"grid point {where}"))
        except ConfigError as exc:
            raise ConfigError(str(exc)) from None
    return configs


def cache_key(config: Config, compare: dict | None) -> str:
    """SHA-256 identifying a point's result: the design, and what compare runs (if any)."""
    payload = {"schema": POINT_SCHEMA, "version": __version__, "design": config.design_dict()}
    if compare is not None:
        dumped = config.model_dump(mode="json", include={"trajectory", "simulation", "controllers"})
        payload["compare"] = {"config": dumped, "request": compare}  # kept apart: both name
        # "controllers" (the config's gains vs the list of names to run)
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


# ----------------------------------------------------------------------------- one point

_PROBLEM = None  # one compiled problem (40) per process: re-solved for every point (DPP)


def _problem():
    global _PROBLEM
    if _PROBLEM is None:
        from slipbench.design.synthesis import Problem40

        _PROBLEM = Problem40()
    return _PROBLEM


def evaluate_point(config_json: dict, compare: dict | None) -> dict:
    """Synthesise, certify and (with ``compare``) simulate one grid point.

    Parameters
    ----------
    config_json : dict
        The point's validated config, ``Config.model_dump(mode="json")``.
    compare : dict or None
        ``{"runs", "seed", "controllers"}`` to run the Monte Carlo compare on a certified point.

    Returns
    -------
    dict
        ``status``, ``reason``, ``mu``, ``eta_bar``, the certificate margins, timings and, with
        ``compare``, ``metrics`` (controller -> metric -> mean).  Never raises for a design
        problem: that is the point's status.
    """
    from slipbench.design.spec import DesignSpec, eta_bar
    from slipbench.design.synthesis import synthesize

    t0 = time.perf_counter()
    out: dict[str, Any] = {"status": "certified", "reason": "", "mu": None, "eta_bar": None}
    config = parse_config(config_json, "grid point")
    try:
        spec = DesignSpec.from_config(config)
    except DesignRefused as exc:
        hi = config.design.slip[1]
        eb = eta_bar(config.robot.max_wheel_speed, config.design.wheel_speed_ref[1], hi)
        return {
            **out,
            "status": "refused",
            "reason": str(exc),
            "eta_bar": eb if hi < 1 else None,
            "point_s": time.perf_counter() - t0,
        }
    out["eta_bar"] = spec.eta_bar
    try:
        result = synthesize(spec, config.design.solver, problem=_problem())
    except DesignInfeasible as exc:
        why = str(exc).split("; ", 1)[1] if "; " in str(exc) else str(exc)
        return {**out, "status": "infeasible", "reason": why, "point_s": time.perf_counter() - t0}
    except SolverFailed as exc:
        return {
            **out,
            "status": "solver_failed",
            "reason": str(exc),
            "point_s": time.perf_counter() - t0,
        }
    cert = result.certificate
    out.update(
        {
            "mu": result.mu,
            **{k: getattr(cert, k) for k in CERT_COLUMNS},
            "compile_s": result.compile_s,
            "solve_s": result.solve_s,
            "certificate_s": result.certificate_s,
            "total_s": result.total_s,
        }
    )
    if not cert.passed:
        out.update(status="uncertified", reason=cert.failures[0])
    elif compare is not None:
        from slipbench.experiments.compare import resolve_controllers, run_compare

        ctrls = resolve_controllers(config, compare["controllers"])
        cmp = run_compare(config, spec, result, ctrls, int(compare["runs"]), int(compare["seed"]))
        out["metrics"] = {c: {m: s.mean for m, s in t.items()} for c, t in cmp.summaries.items()}
    out["point_s"] = time.perf_counter() - t0
    return out


# ----------------------------------------------------------------------------- table


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)  # shortest round-trip form: equal floats give equal bytes
    if isinstance(v, list | tuple | dict):
        return json.dumps(v)
    return str(v)


def rows_to_csv(axes: Sequence[Axis], points: Sequence[tuple], results: Sequence[dict]) -> str:
    """``sweep.csv``: axis values, status, reason, mu, eta_bar, margins, timings, metrics."""
    import csv
    import io

    metric_cols = sorted(
        {f"{c}.{m}" for r in results for c, t in r.get("metrics", {}).items() for m in t}
    )
    header = [a.key for a in axes] + [
        "status",
        "reason",
        "cached",
        "mu",
        "eta_bar",
        *CERT_COLUMNS,
        *TIMING_COLUMNS,
        *metric_cols,
    ]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for values, r in zip(points, results, strict=True):
        metrics = {f"{c}.{m}": v for c, t in r.get("metrics", {}).items() for m, v in t.items()}
        row = [
            *values,
            r["status"],
            r["reason"],
            r.get("cached", False),
            r.get("mu"),
            r.get("eta_bar"),
            *(r.get(k) for k in CERT_COLUMNS),
            *(r.get(k) for k in TIMING_COLUMNS),
            *(metrics.get(k) for k in metric_cols),
        ]
        w.writerow([_cell(v) for v in row])
    return buf.getvalue()
