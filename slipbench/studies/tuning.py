"""The tuning study: does a certified design beat the slip-compensated baselines?

``make study`` sweeps the paper's setup over R, Psi and the state box (``configs/study.yaml``,
``configs/study_grid.yaml``) with ``--compare``; this study reads the compared sweep
(:class:`~slipbench.experiments.sweep.SweepResult`) and answers, per baseline, whether some
certified design of the controllers it varies (:func:`designs`) has a smaller lateral error at
equal or better smoothness (:class:`Verdict`); :func:`judged` attaches the verdicts and the
designs to the sweep, whose ``write`` turns them into ``verdict.md`` and
``tuning_frontier.png`` (docs/guide/baselines.md, "The tuning study").  The controllers come
from the registry's roles, never by name.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from slipbench.closedloop.controllers import registry
from slipbench.experiments.sweep import SweepPoint, SweepResult

__all__ = ["Verdict", "baselines", "designs", "judged", "tuning_verdicts"]


def designs() -> tuple[str, ...]:
    """The controllers whose designs the study varies: those a certificate covers (the
    registry's ``certified``: the scheduled law and the unscheduled design), in table order."""
    return tuple(e.name for e in registry.entries() if e.certified)


def baselines() -> tuple[str, ...]:
    """The baselines the designs are measured against: the laws that compensate the slip
    estimate without a synthesised gain (the registry's ``reads_slip`` and not
    ``needs_gains``), in table order."""
    return tuple(e.name for e in registry.entries() if e.reads_slip and not e.needs_gains)


@dataclass(frozen=True)
class Verdict:
    """Does any certified design beat ``competitor`` on ``y`` at equal or better ``x``?

    ``best`` is the label and controller of the certified design with the smallest ``y`` among
    those whose ``x`` is at most the competitor's (None when there is none); ``beats`` says
    whether its ``y`` is below the competitor's.  Values are Monte Carlo means (simulation
    estimates, not certified bounds).
    """

    competitor: str
    competitor_x: float
    competitor_y: float
    best: tuple[str, str] | None
    best_x: float | None
    best_y: float | None
    beats: bool
    x: str = "virtual_tv"
    y: str = "rms_e_y"
    smoothest: tuple[str, str, float, float] | None = None

    def line(self) -> str:
        head = (
            f"{self.competitor} ({self.y} {self.competitor_y:.4g}, {self.x} "
            f"{self.competitor_x:.4g}): "
        )
        if self.best is None:
            return head + f"no certified design is as smooth ({self.x} <=)"
        label, ctrl = self.best
        verb = "BEATEN by" if self.beats else "not beaten; the best as smooth is"
        text = head + (
            f"{verb} {ctrl} at [{label}] ({self.y} {self.best_y:.4g}, {self.x} {self.best_x:.4g})"
        )
        if self.beats and self.smoothest is not None:
            label, ctrl, vx, vy = self.smoothest
            text += f"; the smoothest that beats it: {ctrl} at [{label}] ({self.y} {vy:.4g}, "
            text += f"{self.x} {vx:.4g})"
        return text


def tuning_verdicts(
    labels: Sequence[str],
    results: Sequence[SweepPoint],
    *,
    x: str = "virtual_tv",
    y: str = "rms_e_y",
) -> list[Verdict]:
    """One :class:`Verdict` per baseline present in the certified points' metrics.

    A baseline's metrics do not depend on the design, so its value is the median over the
    certified points (they are equal up to the simulation's round-off).
    """
    pairs_all = zip(labels, results, strict=True)
    certified = [(lab, r) for lab, r in pairs_all if r.status == "certified"]
    out = []
    tuned = designs()
    for comp in baselines():
        cx = [r.value(f"{comp}.{x}") for _, r in certified]
        cy = [r.value(f"{comp}.{y}") for _, r in certified]
        pairs = [(a, b) for a, b in zip(cx, cy, strict=True) if a is not None and b is not None]
        if not pairs:
            continue
        comp_x, comp_y = (float(np.median(v)) for v in zip(*pairs, strict=True))
        best = smoothest = None
        for lab, r in certified:
            for ctrl in tuned:
                vx, vy = r.value(f"{ctrl}.{x}"), r.value(f"{ctrl}.{y}")
                if vx is None or vy is None or not vx <= comp_x:
                    continue
                if best is None or vy < best[3]:
                    best = (lab, ctrl, vx, vy)
                if vy < comp_y and (smoothest is None or vx < smoothest[2]):
                    smoothest = (lab, ctrl, vx, vy)
        if best is None:
            out.append(Verdict(comp, comp_x, comp_y, None, None, None, False, x, y))
        else:
            lab, ctrl, vx, vy = best
            beats = vy < comp_y
            out.append(Verdict(comp, comp_x, comp_y, (lab, ctrl), vx, vy, beats, x, y, smoothest))
    return out


def judged(result: SweepResult) -> SweepResult:
    """``result`` with the study's verdicts (:func:`tuning_verdicts`) and its designs
    (:func:`designs`, the dots of ``tuning_frontier.png``) attached: what its ``write``,
    ``plot`` and report then show.  The verdicts are empty unless the sweep compared a
    baseline and a design."""
    verdicts = tuning_verdicts(result.labels(), result.results)
    return replace(result, verdicts=tuple(verdicts), tuned=designs())
