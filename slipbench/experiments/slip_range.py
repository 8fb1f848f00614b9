"""What the design's slip range means on a real floor: the warnings of ``synth`` and ``compare``.

The simulator clips every slip estimate into ``design.slip`` before a controller reads it (the
law is certified inside Gamma only).  A robot on a grippy floor slips by about 0, so a range
that excludes 0 (the paper's ``[0.1, 0.3]``) moves every estimate to its nearest edge, and
every slip-aware law (those the controller registry marks ``reads_slip``) drives its wheels by
``1 / (1 - edge)`` off the speeds it means: 11 % too fast at ``i^m = 0.1``.

* :func:`range_warning` is the line ``synth`` prints for such a range.  It suggests a range
  containing 0 with numbers only where they were checked (:data:`CHECKED`, a test solves each
  again); elsewhere it says how to check one.
* :func:`clip_warnings` is the rule ``compare`` and ``sim`` apply to the metrics table: a
  slip-aware controller whose estimate was clipped in more than :data:`CLIP_WARNING_FRACTION`
  of its samples.

Both return text and print nothing.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass

from slipbench.closedloop.controllers import registry
from slipbench.config import Config, apply_overrides, config_sha256, parse_config
from slipbench.config.presets import PAPER
from slipbench.design.spec import slip_range_reasons

__all__ = [
    "CHECKED",
    "CLIP_WARNING_FRACTION",
    "CheckedRange",
    "clip_warnings",
    "range_warning",
    "slip_aware",
]

#: ``compare`` warns for a slip-aware controller whose mean ``slip_clip_fraction`` exceeds this.
CLIP_WARNING_FRACTION = 0.5


@dataclass(frozen=True)
class CheckedRange:
    """A design range containing 0 that was solved and certified for one design.

    Attributes
    ----------
    design : mapping
        The config (as :data:`slipbench.config.presets.PAPER`) whose design, with ``slip``
        replaced, the check holds for (robot, sample time, every other design key).
    slip : (float, float)
        The range that certifies [-].
    mu : float
        Its certified cost bound, rounded to 5 significant digits.
    refuted : (float, float)
        The next wider range tried, which does not certify (infeasible).
    """

    design: Mapping
    slip: tuple[float, float]
    mu: float
    refuted: tuple[float, float]

    @functools.cached_property
    def _sha(self) -> str:
        return config_sha256(parse_config(apply_overrides(self.design, self._set(self.slip))))

    @staticmethod
    def _set(slip) -> dict:
        return {"design.slip": [float(slip[0]), float(slip[1])]}

    def holds_for(self, config: Config) -> bool:
        """Whether ``config``'s design is this one once its slip range is :attr:`slip`."""
        design = config.design.model_copy(update={"slip": self.slip})
        return config_sha256(config.model_copy(update={"design": design})) == self._sha

    def config(self) -> Config:
        """The checked design as a config (what the test solves again)."""
        return parse_config(apply_overrides(self.design, self._set(self.slip)))

    def refuted_config(self) -> Config:
        """The wider range's config (infeasible)."""
        return parse_config(apply_overrides(self.design, self._set(self.refuted)))


#: The checked ranges containing 0 (``tests/experiments/test_slip_range.py`` solves each again).
CHECKED: tuple[CheckedRange, ...] = (CheckedRange(PAPER, (0.0, 0.25), 119.03, (0.0, 0.3)),)


def slip_aware() -> tuple[str, ...]:
    """The registered controllers whose command depends on the slip estimate, in table order."""
    return tuple(e.name for e in registry.entries() if e.reads_slip)


def _pct(x: float) -> str:
    return f"{100.0 * x:.3g} %"


def range_warning(config: Config) -> str | None:
    """The line ``synth`` prints when ``design.slip`` excludes 0 (None when it contains 0, or
    is no range at all: its refusal says why).

    The estimate is clipped to the nearest edge ``i_e`` (``lo > 0``: up to ``lo``; ``hi < 0``:
    down to ``hi``), so a law that divides by ``1 - i_e`` drives its wheels
    ``|1 / (1 - i_e) - 1|`` too fast (``lo > 0``) or too slow (``hi < 0``) on a floor where
    the slip is 0.
    """
    lo, hi = (float(x) for x in config.design.slip)
    if slip_range_reasons(lo, hi) or lo <= 0.0 <= hi:
        return None
    edge, way, wider = (lo, "up", [0.0, hi]) if lo > 0 else (hi, "down", [lo, 0.0])
    bias = abs(1.0 / (1.0 - edge) - 1.0)
    pace = "fast" if lo > 0 else "slow"
    head = (
        f"design.slip [{lo:g}, {hi:g}] excludes 0: on a grippy floor the slip is about 0, so "
        f"every slip estimate is clipped {way} to {edge:g} and every slip-aware law "
        f"({', '.join(slip_aware())}) drives its wheels {_pct(bias)} too {pace}; a range "
        "containing 0 avoids this bias: "
    )
    for checked in CHECKED:
        if checked.holds_for(config):
            a, b = checked.slip
            r = checked.refuted
            return head + (
                f"--set design.slip=[{a:g},{b:g}] certifies for this design (mu {checked.mu:g}; "
                f"[{r[0]:g}, {r[1]:g}] is infeasible)"
            )
    text = f"design.slip=[{wider[0]:g},{wider[1]:g}]"
    return head + (
        f"e.g. --set {text} (not checked for this design: `slipbench synth --set {text}` "
        "says whether it certifies)"
    )


def clip_warnings(summaries: Mapping, slip_bounds) -> tuple[str, ...]:
    """One line per slip-aware controller of ``summaries`` (controller -> metric ->
    :class:`~slipbench.closedloop.metrics.Summary`) whose mean ``slip_clip_fraction`` exceeds
    :data:`CLIP_WARNING_FRACTION`; ``slip_bounds`` is ``design.slip`` [-].

    Controllers that do not read the estimate, and recorded logs (no such metric), are
    skipped; a NaN mean (every run diverged) does not warn.
    """
    lo, hi = (float(x) for x in slip_bounds)
    aware = set(slip_aware())
    out = []
    for name, table in summaries.items():
        summary = table.get("slip_clip_fraction") if name in aware else None
        mean = None if summary is None else summary.mean
        if mean is not None and mean > CLIP_WARNING_FRACTION:
            out.append(
                f"{name}: the estimate was clipped into the design range design.slip "
                f"[{lo:g}, {hi:g}] in {100.0 * mean:.1f} % of samples; the law is biased"
            )
    return tuple(out)
