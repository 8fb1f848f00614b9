"""Advice in config terms: for a design that does not certify, the one-key changes that do.

Each suggestion is a ``--set`` string that was *checked*: the design with that one change was
synthesised and its certificate passed.  The candidates are a fixed set of one-key relaxations
(:data:`RELAXATIONS`); for each, the nearest certifying value is found by bisection between the
current value (or, for eta_bar <= 0, the value where eta_bar becomes positive) and a far value,
re-solving one compiled problem (DPP), within a time budget.  Suggestions come best first: the
smallest relative change.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from slipbench.config import Config, apply_overrides, parse_config
from slipbench.errors import SlipbenchError

__all__ = ["RELAXATIONS", "Suggestion", "advise"]


@dataclass(frozen=True)
class Suggestion:
    """A one-key change that makes the design certify (checked by a solve).

    ``set`` is valid for ``--set``; ``why`` says what it means; ``change`` is the relative size
    of the change (the ordering key); ``mu`` the certified bound with it.
    """

    set: str
    why: str
    change: float
    mu: float

    def to_json(self) -> dict[str, Any]:
        return {"set": self.set, "why": self.why, "mu": self.mu}


@dataclass(frozen=True)
class _Relaxation:
    key: str
    label: str
    #: (config) -> (current value, far value, eta_bar boundary or None)
    bracket: Callable[[Config], tuple[float, float, float | None]]
    #: (config, value) -> the overrides that set it
    overrides: Callable[[Config, float], dict[str, Any]]
    #: value -> the --set string
    text: Callable[[Config, float], str]


def _vec(values) -> str:
    return "[" + ",".join(f"{v:.4g}" for v in values) + "]"


def _eta_slip(c: Config) -> float:
    return 1.0 - c.design.wheel_speed_ref[1] / c.robot.max_wheel_speed


def _eta_vmax(c: Config) -> float:
    return c.design.wheel_speed_ref[1] / (1.0 - c.design.slip[1])


def _eta_vref(c: Config) -> float:
    return c.robot.max_wheel_speed * (1.0 - c.design.slip[1])


def _scaled(key: str, c: Config, f: float) -> list[float]:
    box = getattr(c.design, key)
    out = [v * f for v in box]
    if key == "error_max":
        out[2] = min(out[2], 1.0)  # beyond 1 rad the linear model (14) means little
    return out


RELAXATIONS: tuple[_Relaxation, ...] = (
    _Relaxation(
        "design.slip.1",
        "the largest slip the design covers",
        lambda c: (c.design.slip[1], c.design.slip[0], _eta_slip(c)),
        lambda c, v: {"design.slip.1": v},
        lambda c, v: f"design.slip.1={v:.4g}",
    ),
    _Relaxation(
        "design.performance_box",
        "the performance region Psi, scaled",
        lambda c: (1.0, 0.1, None),
        lambda c, f: {"design.performance_box": _scaled("performance_box", c, f)},
        lambda c, f: f"design.performance_box={_vec(_scaled('performance_box', c, f))}",
    ),
    _Relaxation(
        "design.error_max",
        "the state box, scaled",
        lambda c: (1.0, 3.0, None),
        lambda c, f: {"design.error_max": _scaled("error_max", c, f)},
        lambda c, f: f"design.error_max={_vec(_scaled('error_max', c, f))}",
    ),
    _Relaxation(
        "design.wheel_speed_ref.1",
        "the fastest reference wheel speed the design covers",
        lambda c: (
            c.design.wheel_speed_ref[1],
            c.design.wheel_speed_ref[0]
            + 0.05 * (c.design.wheel_speed_ref[1] - c.design.wheel_speed_ref[0]),
            _eta_vref(c),
        ),
        lambda c, v: {"design.wheel_speed_ref.1": v},
        lambda c, v: f"design.wheel_speed_ref.1={v:.4g}",
    ),
    _Relaxation(
        "robot.max_wheel_speed",
        "a faster actuator limit v^M",
        lambda c: (c.robot.max_wheel_speed, 2.0 * c.robot.max_wheel_speed, _eta_vmax(c)),
        lambda c, v: {"robot.max_wheel_speed": v},
        lambda c, v: f"robot.max_wheel_speed={v:.4g}",
    ),
    _Relaxation(
        "sample_time",
        "a faster control rate",
        lambda c: (c.sample_time, c.sample_time / 4.0, None),
        lambda c, v: {"sample_time": v},
        lambda c, v: f"sample_time={v:.4g}",
    ),
)


def _round_toward(x: float, far: float) -> float:
    """``x`` with 3 significant digits, rounded toward ``far`` (the side that certifies)."""
    if x == 0:
        return x
    q = 10 ** (math.floor(math.log10(abs(x))) - 2)
    return (math.ceil(x / q) if far > x else math.floor(x / q)) * q


def advise(config: Config, *, budget_s: float = 12.0, steps: int = 5) -> tuple[Suggestion, ...]:
    """One-key changes of ``config`` that make it certify, best first (see the module docstring).

    Parameters
    ----------
    config : Config
        A design that does not certify.
    budget_s : float
        Wall-time budget [s]; what is found by then is returned (each suggestion is checked).
    steps : int
        Bisection steps per key.

    Notes
    -----
    A candidate is solved as ``synth`` solves it (the same settings ladder), without the
    infeasibility diagnosis.
    """
    from slipbench.design.spec import DesignSpec
    from slipbench.design.synthesis import Problem40, synthesize

    problems: dict = {}
    t0 = time.perf_counter()
    data = config.model_dump(mode="json")
    solver = config.design.solver
    options = dict(config.design.solver_options)

    def certified_mu(over: dict[str, Any]) -> float | None:
        try:
            spec = DesignSpec.from_config(parse_config(apply_overrides(data, over), "suggestion"))
            problem = problems.setdefault(spec.formulation, Problem40(formulation=spec.formulation))
            result = synthesize(
                spec, solver, problem=problem, solver_options=options, diagnose=False
            )
        except SlipbenchError:
            return None
        return float(result.mu) if result.certificate.passed else None

    out = []
    switches = []
    if config.design.formulation == "shift":
        switches.append(
            (
                "design.formulation=delta",
                {"design.formulation": "delta"},
                "the well-conditioned delta form of (25) (same feasible set)",
            )
        )
    if config.design.solver_options:
        switches.append(
            (
                "design.solver_options={}",
                {"design.solver_options": {}},
                "no solver settings: synth then tries its documented settings ladder",
            )
        )
    for text, over, why in switches:
        if (mu := certified_mu(over)) is not None:
            out.append(Suggestion(text, f"{why}: certifies (mu = {mu:.4g})", 0.0, mu))
    for rel in RELAXATIONS:
        if time.perf_counter() - t0 > budget_s:
            break
        x0, far, boundary = rel.bracket(config)
        if (
            boundary is not None
            and not math.isclose(boundary, x0)
            and (far - x0) * (boundary - x0) > 0
        ):
            x0 = boundary  # no value short of the eta_bar boundary can work
        if abs(far - x0) <= 0:
            continue
        mu_far = certified_mu(rel.overrides(config, far))
        if mu_far is None:
            continue
        bad, good, mu = x0, far, mu_far
        for _ in range(steps):
            if time.perf_counter() - t0 > budget_s:
                break
            mid = 0.5 * (bad + good)
            m = certified_mu(rel.overrides(config, mid))
            if m is None:
                bad = mid
            else:
                good, mu = mid, m
        rounded = _round_toward(good, far)
        if rounded != good and (m := certified_mu(rel.overrides(config, rounded))) is not None:
            good, mu = rounded, m
        start = rel.bracket(config)[0]
        change = abs(good - start) / abs(start) if start else abs(good)
        text = rel.text(config, good)
        why = f"{rel.label}: {start:.4g} -> {good:.4g} certifies (mu = {mu:.4g})"
        if boundary is not None and x0 == boundary:
            side = "<" if far < boundary else ">"
            why += f"; eta_bar > 0 needs {side} {boundary:.4g}"
        if rel.key in ("design.performance_box", "design.error_max"):
            why = f"{rel.label} by {good:.3g}: certifies (mu = {mu:.4g})"
        out.append(Suggestion(text, why, change, mu))
    return tuple(sorted(out, key=lambda s: s.change))
