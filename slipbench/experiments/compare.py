"""Assemble controllers from a config and an artefact, and run them on shared noise.

No files and no printing here: the CLI commands ``sim`` and ``compare`` call :func:`run_compare`
and hand the result to :mod:`slipbench.report.figures`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.controllers import Adaptive, AdaptiveLP, Canudas, SlipCompensated
from slipbench.closedloop.controllers.base import Controller
from slipbench.closedloop.metrics import Summary, per_run_metrics, summarize_runs
from slipbench.closedloop.simulate import Scenario, Traces, build_scenario, run_noise, simulate
from slipbench.config.schema import CONTROLLER_NAMES, BaselineParams, Config
from slipbench.design.artifact import GainArtifact
from slipbench.design.spec import DesignSpec
from slipbench.errors import UsageError

__all__ = ["CompareResult", "make_controller", "resolve_controllers", "run_compare"]


def _unknown(name: str) -> UsageError:
    return UsageError(f"unknown controller {name!r}; expected one of {', '.join(CONTROLLER_NAMES)}")


def make_controller(name: str, params, artifact: GainArtifact, spec: DesignSpec) -> Controller:
    """The controller ``name`` with its config ``params`` and the artefact's gains."""
    b = spec.wheel_base
    if name in ("canudas", "canudas_nonlinear", "slip_compensated"):
        p = params if isinstance(params, BaselineParams) else BaselineParams()
        if name == "slip_compensated":
            return SlipCompensated(b, p.zeta, p.beta)
        return Canudas(b, p.zeta, p.beta, nonlinear=name == "canudas_nonlinear")
    if name == "adaptive":
        return Adaptive(artifact.gains, artifact.vertices, b)
    if name == "adaptive_lp":
        return AdaptiveLP(
            artifact.gains, artifact.vertices, b, sample_time=spec.sample_time, model=spec.model
        )
    raise _unknown(name)


def resolve_controllers(config: Config, names: Sequence[str] | None) -> dict[str, object]:
    """Name -> params: the config's controllers, or ``names`` (each must be a known one; blanks
    around names are ignored, and no name at all means the config's controllers)."""
    enabled = config.controllers.enabled()
    names = [n.strip() for n in names or () if n.strip()]
    if not names:
        return enabled
    out = {}
    for name in names:
        if name not in CONTROLLER_NAMES:
            raise _unknown(name)
        out[name] = enabled.get(name)
    return out


@dataclass(frozen=True, eq=False)
class CompareResult:
    """Traces, per-run metrics and summaries of each controller on the same runs."""

    scenario: Scenario
    traces: dict[str, Traces]
    per_run: dict[str, dict[str, NDArray]]
    summaries: dict[str, dict[str, Summary]]
    runs: int
    seed: int


def run_compare(
    config: Config,
    spec: DesignSpec,
    artifact: GainArtifact,
    controllers: dict[str, object],
    runs: int,
    seed: int,
    *,
    scenario: Scenario | None = None,
    on_step: Callable[[str, int], None] | None = None,
) -> CompareResult:
    """Simulate every controller on the same ``runs`` noise draws and summarise.

    ``scenario`` is :func:`build_scenario` of ``config`` and ``spec``, when the caller has it.
    """
    scenario = build_scenario(config, spec) if scenario is None else scenario
    noise = run_noise(seed, runs, scenario.steps)
    traces, per_run, summaries = {}, {}, {}
    for name, params in controllers.items():
        ctrl = make_controller(name, params, artifact, spec)
        step = (lambda k, name=name: on_step(name, k)) if on_step is not None else None
        tr = simulate(scenario, ctrl, runs, seed, noise=noise, on_step=step)
        m = per_run_metrics(
            tr, artifact.P, np.asarray(spec.error_max), spec.max_wheel_speed, spec.sample_time
        )
        traces[name], per_run[name] = tr, m
        summaries[name] = summarize_runs(m, tr.diverged)
    return CompareResult(scenario, traces, per_run, summaries, runs, seed)
