"""The certificate, closed: a slip estimator's bound against the error the design tolerates.

The robust design certifies its law for ``|i - i_hat| <= delta*`` per wheel (``delta*`` the
design's :attr:`~slipbench.design.gains.CertifiedGains.slip_error_tolerated`; 0.01203 for the
paper design).  With ``simulation.estimator: ekf | interval`` every sample has the estimator's
bound ``delta(k)`` on that error (:mod:`slipbench.closedloop.estimators.sensing`), so each run
says in which share of its samples the certificate's assumption held
(``slip_bound_within_tolerance_fraction``, :data:`~slipbench.closedloop.metrics.ESTIMATOR_METRICS`).

This module gives the compare what it needs for that: the :class:`MetricSpec` with delta*
(:func:`metric_spec_of`), the lines that say which estimator ran and what its bound is
(:func:`estimator_lines`), and the advice: a ``design.slip_estimate_error`` the estimator's
steady bound asks for (:func:`advise_bound`, the :data:`PERCENTILE` th percentile of
``delta(k)`` over the samples of the runs kept), for a robust design that tolerates it.  Whether
that design certifies is for ``slipbench synth`` to say (docs/guide/estimators.md measures it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from slipbench.closedloop.traces import MetricSpec, Traces

__all__ = ["PERCENTILE", "BoundAdvice", "advise_bound", "estimator_lines", "metric_spec_of"]

#: The percentile of ``delta(k)`` over the samples that the advice takes as the steady bound.
PERCENTILE = 95.0


def metric_spec_of(prep, gains) -> MetricSpec:
    """The :class:`~slipbench.closedloop.traces.MetricSpec` a compare of ``prep`` streams its
    metrics with: the ellipsoid of ``gains``, the state box and, when an estimator runs, the
    design's delta* (``gains.slip_error_tolerated``: stored by synth, else computed once)."""
    sc = prep.scenario
    tolerance = math.inf if sc.estimator is None else float(gains.slip_error_tolerated)
    return sc.metric_spec(gains.P, prep.spec.error_max, tolerance)


@dataclass(frozen=True)
class BoundAdvice:
    """A ``design.slip_estimate_error`` from an estimator's bound.

    Attributes
    ----------
    delta : float
        The :data:`PERCENTILE` th percentile of ``delta(k)`` (the larger wheel's) over every
        sample of the runs kept [-].
    samples : int
        How many samples it is over.
    tolerance : float
        delta* of the design that ran [-].
    width : float
        The design's slip range ``hi - lo`` [-]: a robust design tolerates less than it.
    """

    delta: float
    samples: int
    tolerance: float
    width: float

    @property
    def advised(self) -> float:
        """The ``design.slip_estimate_error`` advised [-]: ``delta`` rounded up to 3
        significant digits (never below the bound)."""
        return float(_up(self.delta))

    @property
    def possible(self) -> bool:
        """Whether a robust design could be asked for it (``delta`` below the range's width)."""
        return bool(self.delta < self.width)

    def line(self) -> str:
        """The suggestion ``compare`` prints, one line."""
        head = (
            f"slip bound: its {PERCENTILE:g}th percentile over {self.samples} samples is "
            f"{self.delta:.4g}, delta* of this design {self.tolerance:.4g}"
        )
        if self.delta <= self.tolerance:
            return f"{head}: this design tolerates it"
        if not self.possible:
            return (
                f"{head}; no robust design tolerates it (design.slip_estimate_error must be "
                f"below the slip range's width {self.width:g}): better sensors or a smaller "
                "simulation.estimator_options.slip_rate"
            )
        return (
            f"{head}; advice: --set design.slip_estimate_error={_up(self.delta)} for a robust "
            "design that tolerates it (slipbench synth says whether it certifies)"
        )


def _up(x: float) -> str:
    """``x`` rounded up to 3 significant digits (the advice must not be below the bound)."""
    if x <= 0:
        return "0"
    scale = 10.0 ** (math.floor(math.log10(x)) - 2)
    return f"{math.ceil(x / scale - 1e-9) * scale:.3g}"


def advise_bound(traces: Mapping[str, Traces], tolerance: float, slip_bounds) -> BoundAdvice | None:
    """The advice from the bounds of ``traces`` (every controller's, pooled; None when no
    estimator's bound is there, the oracle)."""
    bounds = [
        tr.slip_bound.max(axis=-1).ravel() for tr in traces.values() if tr.slip_bound is not None
    ]
    if not bounds:
        return None
    pooled = np.concatenate(bounds)
    pooled = pooled[np.isfinite(pooled)]
    if pooled.size == 0:
        return None
    lo, hi = (float(v) for v in slip_bounds)
    delta = float(np.percentile(pooled, PERCENTILE))
    return BoundAdvice(delta, int(pooled.size), float(tolerance), hi - lo)


def estimator_lines(scenario, tolerance: float) -> tuple[str, ...]:
    """The line that says which slip estimator ran and what its bound is (empty for the
    oracle): printed above the metrics, as the plant's."""
    from slipbench.closedloop.estimators.sensing import bound_label, name_of

    if scenario.estimator is None:
        return ()
    name = name_of(scenario.estimator)
    return (
        f"estimator: {name} (simulation.sensors); {bound_label(scenario.estimator)}; held to "
        f"delta* = {tolerance:.4g} of the design",
    )
