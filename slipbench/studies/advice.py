"""Advice in config terms: for a design that does not certify, the config changes that do.

Each suggestion is one or two ``--set`` strings that were *checked*: their exact text, parsed
back as ``--set`` items, was prepared and solved the way ``slipbench synth`` solves it
(:func:`slipbench.experiments.obtain.solve_scheduled`: a freshly built problem, the config's
settings ladder) and the certificate passed.

The search, in stages, within one time budget:

1. one-key changes (:data:`RELAXATIONS`): for each, the edge between the current value (or, for
   eta_bar <= 0, the value where eta_bar turns positive) and a far value is found by bisection
   with a cheap probe (one solve of one DPP-compiled problem with the ladder's first rung; an
   ``optimal`` or ``optimal_inaccurate`` answer counts as "solvable");
2. if none certifies, changes of a whole vector (:data:`VECTOR_RELAXATIONS`): the reference
   speed range scaled as a whole, and the state box and Psi scaled together;
3. if still none, two-key changes: one of :data:`PAIR_FIRST` set half way to its far value,
   and another relaxation searched on top of it.

A design robust to a slip-estimate error (``design.slip_estimate_error > 0``) first gets
:data:`DELTA_RELAXATION`: the largest error bound that certifies, by :data:`DELTA_STEPS`
bisection steps between 0 (exact slip) and the asked bound, each probe a rate search of the
robust problem on its coarsest cover (:func:`slipbench.design.rate_search.search_rate`, ~10
solves), run in full whatever the budget (a robust solve takes ~15 s, so the advice on such a
design takes a minute or two); its probes for the other keys are robust too.

The bisection edge is never printed (the problem is at its worst conditioned there): a value a
tenth of the way from the edge toward the far end (the roundest number between 1/20 and 3/20
of the way) is checked, then 3/10 and 6/10 (likewise rounded) and the far end, and the first
that certifies is suggested.
Suggestions come best first: the smallest relative change.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from slipbench.config import Config, apply_overrides, parse_config
from slipbench.errors import SlipbenchError

__all__ = [
    "DELTA_RELAXATION",
    "PAIR_FIRST",
    "RELAXATIONS",
    "VECTOR_RELAXATIONS",
    "Suggestion",
    "advise",
]

#: Where a suggestion is checked, as fractions of the way from the bisection edge to the far end.
MARGINS = (0.1, 0.3, 0.6, 1.0)


@dataclass(frozen=True)
class Suggestion:
    """A config change that makes the design certify (checked through synth's own solve).

    ``sets`` are ``--set`` items (one or two); ``set`` joins them for ``--set <set>``; ``why``
    says what it means; ``change`` is the relative size of the change (the ordering key); ``mu``
    the certified bound with it.
    """

    sets: tuple[str, ...]
    why: str
    change: float
    mu: float

    @property
    def set(self) -> str:
        """The items as typed after one ``--set`` (``a=1 --set b=2`` for two keys)."""
        return " --set ".join(self.sets)

    def args(self) -> list[str]:
        """``["--set", item, ...]`` for a command line."""
        return [x for item in self.sets for x in ("--set", item)]

    def to_json(self) -> dict[str, Any]:
        return {"set": self.set, "sets": list(self.sets), "why": self.why, "mu": self.mu}


@dataclass(frozen=True)
class _Relaxation:
    key: str
    label: str
    #: (config) -> (current value, far value, eta_bar boundary or None)
    bracket: Callable[[Config], tuple[float, float, float | None]]
    #: (config, value) -> the --set items that set it
    text: Callable[[Config, float], tuple[str, ...]]
    #: a scale factor of a vector (True) or the value itself (False, rounded when suggested)
    factor: bool = False


def _num(v: float) -> str:
    return f"{v:.4g}"


def _vec(values) -> str:
    return "[" + ",".join(_num(v) for v in values) + "]"


def _eta_slip(c: Config) -> float:
    return 1.0 - c.design.wheel_speed_ref[1] / c.robot.max_wheel_speed


def _eta_vmax(c: Config) -> float:
    return c.design.wheel_speed_ref[1] / (1.0 - c.design.slip[1])


def _eta_vref(c: Config) -> float:
    return c.robot.max_wheel_speed * (1.0 - c.design.slip[1])


def _eta_ref_factor(c: Config) -> float:
    return _eta_vref(c) / c.design.wheel_speed_ref[1]


def _scaled(key: str, c: Config, f: float) -> list[float]:
    box = getattr(c.design, key)
    out = [v * f for v in box]
    if key == "error_max":
        out[2] = min(out[2], 1.0)  # beyond 1 rad the linear model (14) means little
    return out


def _one(key: str) -> Callable[[Config, float], tuple[str, ...]]:
    return lambda c, v: (f"{key}={_num(v)}",)


def _box(key: str) -> Callable[[Config, float], tuple[str, ...]]:
    return lambda c, f: (f"design.{key}={_vec(_scaled(key, c, f))}",)


RELAXATIONS: tuple[_Relaxation, ...] = (
    _Relaxation(
        "design.slip.1",
        "the largest slip the design covers",
        lambda c: (c.design.slip[1], c.design.slip[0], _eta_slip(c)),
        _one("design.slip.1"),
    ),
    _Relaxation(
        "design.performance_box",
        "the performance region Psi, scaled",
        lambda c: (1.0, 0.1, None),
        _box("performance_box"),
        factor=True,
    ),
    _Relaxation(
        "design.error_max",
        "the state box, scaled",
        lambda c: (1.0, 3.0, None),
        _box("error_max"),
        factor=True,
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
        _one("design.wheel_speed_ref.1"),
    ),
    _Relaxation(
        "robot.max_wheel_speed",
        "a faster actuator limit v^M",
        lambda c: (c.robot.max_wheel_speed, 2.0 * c.robot.max_wheel_speed, _eta_vmax(c)),
        _one("robot.max_wheel_speed"),
    ),
    _Relaxation(
        "sample_time",
        "a faster control rate",
        lambda c: (c.sample_time, c.sample_time / 4.0, None),
        _one("sample_time"),
    ),
)

VECTOR_RELAXATIONS: tuple[_Relaxation, ...] = (
    _Relaxation(
        "design.wheel_speed_ref",
        "the reference speed range, scaled as a whole",
        lambda c: (1.0, 0.05, _eta_ref_factor(c)),
        lambda c, f: (f"design.wheel_speed_ref={_vec(v * f for v in c.design.wheel_speed_ref)}",),
        factor=True,
    ),
    _Relaxation(
        "design.error_max+design.performance_box",
        "the state box and Psi, scaled together",
        lambda c: (1.0, 0.1, None),
        lambda c, f: (*_box("error_max")(c, f), *_box("performance_box")(c, f)),
        factor=True,
    ),
)

#: The error bound a robust design tolerates: from the asked bound down to exact slip.
DELTA_RELAXATION = _Relaxation(
    "design.slip_estimate_error",
    "the slip-estimate error the design tolerates",
    lambda c: (c.design.slip_estimate_error, 0.0, None),
    _one("design.slip_estimate_error"),
)
#: Bisection steps of :data:`DELTA_RELAXATION` (resolution: the asked bound / 2^steps).
DELTA_STEPS = 3

#: The changes a two-key suggestion starts from (set half way to their far value).
PAIR_FIRST = ("design.wheel_speed_ref", "robot.max_wheel_speed", "sample_time")


def _round_toward(x: float, far: float) -> float:
    """``x`` with 3 significant digits, rounded toward ``far`` (the side that certifies)."""
    if x == 0:
        return x
    q = 10 ** (math.floor(math.log10(abs(x))) - 2)
    return (math.ceil(x / q) if far > x else math.floor(x / q)) * q


def _roundest(a: float, b: float, near: float | None = None) -> float:
    """The number with the fewest significant digits in [a, b] (either order), nearest ``near``
    (default ``b``)."""
    lo, hi = min(a, b), max(a, b)
    near = b if near is None else near
    top = max(abs(lo), abs(hi))
    if top == 0:
        return near
    e = math.floor(math.log10(top))
    for digits in range(6):
        for step in (10.0 ** (e - digits) * 5, 10.0 ** (e - digits)):
            k_lo, k_hi = math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9)
            if k_lo <= k_hi:
                k = min(max(round(near / step), k_lo), k_hi)
                return float(f"{k * step:.12g}")
    return near


class _Search:
    """Probes and checks against one config, within a deadline."""

    def __init__(self, config: Config, budget_s: float, steps: int) -> None:
        self.config = config
        self.data = config.model_dump(mode="json")
        self.deadline = time.perf_counter() + budget_s
        self.steps = steps
        self.problems: dict = {}

    def late(self) -> bool:
        return time.perf_counter() > self.deadline

    def parsed(self, sets: tuple[str, ...]) -> Config:
        return parse_config(apply_overrides(self.data, list(sets)), "suggestion")

    def probe(self, sets: tuple[str, ...]) -> bool:
        """Cheap: one solve of one compiled problem with the ladder's first rung."""
        import cvxpy as cp

        from slipbench.design.formulation import Problem40
        from slipbench.design.ladder import ladder
        from slipbench.design.rate_search import search_rate
        from slipbench.design.spec import DesignSpec
        from slipbench.design.synthesis import COVER_SPLITS

        try:
            cfg = self.parsed(sets)
            spec = DesignSpec.from_config(cfg)
            first = ladder(spec, cfg.design.solver, cfg.design.solver_options)[0]
            splits = COVER_SPLITS[0] if spec.robust else None
            key = (first.formulation, splits)
            if key not in self.problems:
                self.problems[key] = Problem40(formulation=first.formulation, cover_splits=splits)
            problem = self.problems[key]
            if spec.robust:  # some rate feasible on the coarsest cover
                return math.isfinite(search_rate(problem, spec, first, refine=False).mu)
            raw = problem.solve(spec, first.solver, **first.options)
        except SlipbenchError:
            return False
        return raw.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and raw.mu is not None

    def check(self, sets: tuple[str, ...]) -> float | None:
        """mu when ``sets``, parsed back as ``--set``, certifies as ``synth`` solves it."""
        from slipbench.experiments.obtain import solve_scheduled
        from slipbench.experiments.prepare import prepare

        try:
            prep = prepare(self.parsed(sets), closed_loop=False)
            result = solve_scheduled(prep, diagnose=False)
        except SlipbenchError:
            return None
        return float(result.mu) if result.certificate.passed else None

    def relax(
        self,
        rel: _Relaxation,
        base: tuple[str, ...] = (),
        label: str = "",
        *,
        steps: int | None = None,
        patient: bool = False,
    ) -> Suggestion | None:
        """Bisect ``rel`` (on top of the items ``base``), then check values with margin;
        ``steps`` bisection steps (default: the search's), all of them when ``patient``."""
        steps = self.steps if steps is None else steps
        late = (lambda: False) if patient else self.late
        try:
            cfg = self.parsed(base) if base else self.config
        except SlipbenchError:
            return None
        start, far, boundary = rel.bracket(cfg)
        x0 = start
        if (
            boundary is not None
            and not math.isclose(boundary, x0)
            and (far - x0) * (boundary - x0) > 0
        ):
            x0 = boundary  # no value short of the eta_bar boundary can work
        if abs(far - x0) <= 0 or late():
            return None
        items = lambda v: (*base, *rel.text(cfg, v))  # noqa: E731
        if not self.probe(items(far)):
            return None
        bad, good = x0, far
        for _ in range(steps):
            if late():
                break
            mid = 0.5 * (bad + good)
            if self.probe(items(mid)):
                good = mid
            else:
                bad = mid
        for i, frac in enumerate(MARGINS):
            if i and late():
                break
            target = good + frac * (far - good)
            if frac < 1:  # the roundest value within half a step of the target
                lo, hi = good + 0.5 * frac * (far - good), good + 1.5 * frac * (far - good)
                value = _roundest(lo, hi, target)
            else:
                value = far
            sets = items(value)
            mu = self.check(sets)
            if mu is None:
                continue
            change = abs(value - start) / abs(start) if start else abs(value)
            if rel.factor:
                why = f"{rel.label} by {value:.3g}: certifies (mu = {mu:.4g})"
            else:
                why = f"{rel.label}: {start:.4g} -> {value:.4g} certifies (mu = {mu:.4g})"
                if boundary is not None and x0 == boundary:
                    side = "<" if far < boundary else ">"
                    why += f"; eta_bar > 0 needs {side} {boundary:.4g}"
            if label:
                why = f"{label}, and {why}"
            return Suggestion(sets, why, change + (1.0 if base else 0.0), mu)
        return None


def advise(config: Config, *, budget_s: float = 12.0, steps: int = 5) -> tuple[Suggestion, ...]:
    """Config changes of ``config`` that make it certify, best first (see the module docstring).

    Parameters
    ----------
    config : Config
        A design that does not certify.
    budget_s : float
        Wall-time budget [s]: no probe or check starts after it, except the first check of a
        finished bisection (what is found by then is returned; each suggestion is checked).
    steps : int
        Bisection steps per key.
    """
    search = _Search(config, budget_s, steps)
    out: list[Suggestion] = []
    switches = []
    if config.design.formulation == "shift":
        switches.append(
            (
                "design.formulation=delta",
                "the well-conditioned delta form of (25) (same feasible set)",
            )
        )
    if config.design.solver_options:
        switches.append(
            (
                "design.solver_options={}",
                "no solver settings: synth then tries its documented settings ladder without "
                "the given ones merged into each rung",
            )
        )
    for text, why in switches:
        if (mu := search.check((text,))) is not None:
            out.append(Suggestion((text,), f"{why}: certifies (mu = {mu:.4g})", 0.0, mu))
    if config.design.slip_estimate_error > 0 and not out:
        found = search.relax(DELTA_RELAXATION, steps=DELTA_STEPS, patient=True)
        out += [found] if found is not None else []
    for stage in (RELAXATIONS, VECTOR_RELAXATIONS):
        if out:
            break
        for rel in stage:
            if (s := search.relax(rel)) is not None:
                out.append(s)
    if not out:
        everything = {r.key: r for r in (*RELAXATIONS, *VECTOR_RELAXATIONS)}
        for key in PAIR_FIRST:
            if out or search.late():
                break
            first = everything[key]
            cfg = config
            start, far, boundary = first.bracket(cfg)
            if boundary is not None and (far - start) * (boundary - start) > 0:
                start = boundary
            half = 0.5 * (start + far)
            base = first.text(cfg, half)
            label = f"{first.label} ({' '.join(base)})"
            for rel in everything.values():
                if rel.key == key or search.late():
                    continue
                if (s := search.relax(rel, base, label)) is not None:
                    out.append(s)
                    break
    return tuple(sorted(out, key=lambda s: s.change))
