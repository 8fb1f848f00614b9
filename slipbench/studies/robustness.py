"""The robustness study: what the certificate still says when the slip is estimated.

For each case (a config, optionally at another sample time):

1. the nominal design (40) and its certified tolerance ``delta*`` (with the bound at which a
   counterexample was found), :func:`slipbench.design.robust.slip_error_bounds`;
2. robust designs (``design.slip_estimate_error = delta``) over a grid of ``delta``, then a
   bisection between the last that certifies and the first that does not: mu against delta;
3. the closed loop of the law (42)-(44) with the nominal and with a robust design, under the
   paper's noise (Gaussian estimate error) and under the same noise bounded at the robust
   design's delta: rms_e_y, virtual_tv, slip_error_max, ellipsoid_exit_fraction;
4. the share of the simulated samples (paper noise) whose estimate error exceeds the nominal
   design's ``delta*``.

Everything is computed here; :mod:`slipbench.report.robustness` writes the table and figure.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from slipbench.config import load_config
from slipbench.design import robust
from slipbench.errors import SlipbenchError
from slipbench.experiments.compare import simulate_compare
from slipbench.experiments.obtain import certified_gains, solve, solve_scheduled
from slipbench.experiments.prepare import prepare
from slipbench.experiments.requests import MonteCarlo

__all__ = [
    "DELTA_GRID",
    "CaseResult",
    "ClosedLoopRow",
    "DesignPoint",
    "RobustnessCase",
    "robustness",
    "run_case",
]

#: Estimate error bounds of the robust designs [-] (the grid stops at the first that fails).
DELTA_GRID = (0.005, 0.01, 0.015, 0.02, 0.03, 0.05, 0.075, 0.1)
#: Bisection steps between the last certified and the first failed grid point.
BISECTION_STEPS = 3
#: The robust design the closed loop uses: this bound, or the largest certified if smaller.
CLOSED_LOOP_DELTA = 0.01
#: The metrics of the closed-loop table.
METRICS = (
    "rms_e_y",
    "virtual_tv",
    "slip_error_max",
    "ellipsoid_exit_fraction",
    "diverged_fraction",
)
#: e(0) is scaled into both designs' ellipsoids at this level (an exit needs a start inside).
START_LEVEL = 0.8


@dataclass(frozen=True)
class RobustnessCase:
    """A config of the study and the overrides that make it (e.g. another sample time)."""

    label: str
    config: str
    overrides: dict = field(default_factory=dict)


@dataclass(frozen=True)
class DesignPoint:
    """One robust synthesis: ``delta`` [-], its ``mu``, whether it certified, its ``delta*``."""

    delta: float
    certified: bool
    mu: float = float("nan")
    slip_error_tolerated: float = float("nan")
    reason: str = ""


@dataclass(frozen=True)
class ClosedLoopRow:
    """Metric means over the runs of one design under one noise (``values[metric]``)."""

    design: str
    noise: str
    values: dict[str, float]


@dataclass(frozen=True)
class CaseResult:
    """What :func:`run_case` measured for one case."""

    label: str
    sample_time: float
    slip_std: float
    nominal_mu: float
    nominal_tolerated: float
    nominal_refuted: float
    designs: tuple[DesignPoint, ...]
    largest_certified: float
    closed_loop_delta: float
    closed_loop: tuple[ClosedLoopRow, ...]
    initial_error: tuple[float, float, float]
    runs: int
    exceed_share: float
    exceed_samples: int

    def to_json(self) -> dict:
        """Plain data (non-finite floats stay floats; the writer maps them to null)."""
        return {
            "label": self.label,
            "sample_time": self.sample_time,
            "slip_std": self.slip_std,
            "nominal_mu": self.nominal_mu,
            "nominal_slip_error_tolerated": self.nominal_tolerated,
            "nominal_slip_error_refuted": self.nominal_refuted,
            "robust_designs": [vars(d) for d in self.designs],
            "largest_certified_slip_error": self.largest_certified,
            "closed_loop_slip_error": self.closed_loop_delta,
            "closed_loop": [vars(r) for r in self.closed_loop],
            "initial_error": list(self.initial_error),
            "runs": self.runs,
            "share_of_samples_beyond_nominal_tolerance": self.exceed_share,
            "samples": self.exceed_samples,
        }


def _robust(case: RobustnessCase, delta: float):
    try:  # the scheduled design only: the unscheduled one and synth's figures are not needed
        prep = prepare(
            load_config(case.config, {**case.overrides, "design.slip_estimate_error": delta}),
            closed_loop=False,
        )
        r = solve_scheduled(prep)
    except SlipbenchError as exc:  # a bound the config refuses is a point that does not certify
        return None, DesignPoint(delta, False, reason=str(exc).splitlines()[0])
    if not r.certificate.passed:
        return None, DesignPoint(
            delta, False, float(r.mu), reason="; ".join(r.certificate.failures)
        )
    g = certified_gains(prep, r)
    tol = robust.slip_error_tolerated(prep.spec, g.P, g.gains)
    return g, DesignPoint(delta, True, float(g.mu), tol)


def run_case(
    case: RobustnessCase, runs: int, seed: int = 0, log: Callable[[str], None] = lambda s: None
) -> CaseResult:
    """Measure one case (minutes: each robust synthesis is a few to tens of seconds)."""
    prep = prepare(load_config(case.config, case.overrides), closed_loop=False)
    cfg = prep.config
    nominal = solve(prep)
    tol, refuted = robust.slip_error_bounds(prep.spec, nominal.P, nominal.gains)
    log(f"{case.label}: nominal mu = {nominal.mu:.4g}, delta* = {tol:.4g} (refuted {refuted:.4g})")

    points: list[DesignPoint] = []
    designs: dict[float, object] = {}
    good, bad = 0.0, None
    for delta in DELTA_GRID:
        g, point = _robust(case, delta)
        points.append(point)
        log(f"  robust delta = {delta:g}: " + (f"mu = {point.mu:.4g}" if g else point.reason))
        if g is None:
            bad = delta
            break
        designs[delta], good = g, delta
    if bad is not None and good > 0:
        lo, hi = good, bad
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            g, point = _robust(case, mid)
            points.append(point)
            if g is None:
                hi = mid
            else:
                designs[mid], lo = g, mid
        good = lo
    points.sort(key=lambda p: p.delta)

    cl_delta = min(CLOSED_LOOP_DELTA, good)
    rows: list[ClosedLoopRow] = []
    start = tuple(float(x) for x in cfg.simulation.initial_error)
    exceed, samples = float("nan"), 0
    if cl_delta > 0:
        robust_g = designs[cl_delta]
        e0 = np.asarray(start)
        worst = max(float(e0 @ g.P @ e0) for g in (nominal, robust_g))
        if worst > START_LEVEL:
            e0 = e0 * np.sqrt(START_LEVEL / worst)
        start = tuple(float(x) for x in e0)
        noises = {
            f"paper (Gaussian, std {cfg.simulation.noise.slip_std:g})": {},
            f"bounded at {cl_delta:g}": {"simulation.noise.slip_error_bound": cl_delta},
        }
        for noise, extra in noises.items():
            over = {**case.overrides, **extra, "simulation.initial_error": list(start)}
            for name, g, d in (
                ("nominal", nominal, 0.0),
                (f"robust {cl_delta:g}", robust_g, cl_delta),
            ):
                c = load_config(case.config, {**over, "design.slip_estimate_error": d})
                res = simulate_compare(prepare(c, ["adaptive"]), g, MonteCarlo(runs, seed))
                values = {m: res.summaries["adaptive"][m].mean for m in METRICS}
                rows.append(ClosedLoopRow(name, noise, values))
                log(
                    f"  {name} under {noise}: "
                    + ", ".join(f"{k} {v:.4g}" for k, v in values.items())
                )
                if name == "nominal" and not extra:
                    tr = res.traces["adaptive"]
                    err = np.abs(tr.slip_est - tr.slip).max(axis=-1)
                    ok = np.isfinite(err)
                    samples = int(ok.sum())
                    exceed = float((err[ok] > tol).mean()) if samples else float("nan")
    return CaseResult(
        label=case.label,
        sample_time=float(cfg.sample_time),
        slip_std=float(cfg.simulation.noise.slip_std),
        nominal_mu=float(nominal.mu),
        nominal_tolerated=float(tol),
        nominal_refuted=float(refuted),
        designs=tuple(points),
        largest_certified=float(good),
        closed_loop_delta=float(cl_delta),
        closed_loop=tuple(rows),
        initial_error=start,
        runs=int(runs),
        exceed_share=exceed,
        exceed_samples=samples,
    )


def default_cases() -> Sequence[RobustnessCase]:
    """The guide's robustness-study cases: paper config at 0.1 s and 0.02 s, two presets."""
    return (
        RobustnessCase("paper, T_m = 0.1 s", "configs/paper.yaml"),
        RobustnessCase("paper, T_m = 0.02 s", "configs/paper.yaml", {"sample_time": 0.02}),
        RobustnessCase("jackal (0.02 s)", "configs/robots/jackal.yaml"),
        RobustnessCase("turtlebot3_burger (0.05 s)", "configs/robots/turtlebot3_burger.yaml"),
    )


def robustness(
    configs: Sequence[Path | str] | None = None,
    runs: int = 100,
    seed: int = 0,
    *,
    out: Path | str | None = None,
    log: Callable[[str], None] | None = None,
) -> list[CaseResult]:
    """The slip-estimation study of the user guide (minutes): per config (default
    :func:`default_cases`: the paper config at 0.1 s and 0.02 s, jackal, turtlebot3_burger) the
    nominal delta*, robust designs' mu against delta, and the closed loop of nominal vs robust
    designs under Gaussian and bounded estimate noise (``runs`` runs of root seed ``seed``).

    Every config is validated before the first solve.  One :class:`CaseResult` per case; with
    ``out``, ``robustness.md``, ``robustness.json`` and ``mu_vs_delta.png`` are written there,
    all or nothing; ``log(line)`` as each step ends.

    Examples
    --------
    >>> import slipbench.api as api
    >>> (case,) = api.robustness(["configs/paper.yaml"], runs=10)  # doctest: +SKIP
    >>> case.nominal_tolerated > 0  # doctest: +SKIP
    True
    """
    from slipbench.io import staged_output
    from slipbench.report.robustness import write_robustness

    mc = MonteCarlo(runs, seed)
    log = log or (lambda s: None)
    cases = [RobustnessCase(Path(c).stem, str(c)) for c in configs] if configs else default_cases()
    for case in cases:  # every config validated before the first solve
        load_config(case.config, case.overrides)
    if out is None:
        return [run_case(c, mc.runs, mc.seed, log) for c in cases]
    with staged_output(Path(out)) as stage:
        results = [run_case(c, mc.runs, mc.seed, log) for c in cases]
        write_robustness(results, stage)
    return results
