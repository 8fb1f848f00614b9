"""What a certified design tolerates of slip-estimation error: the figures stored and reported.

Every certified design (the scheduled one and the unscheduled ``lmi_fixed``) is analysed with
:mod:`slipbench.design.robust` when it is synthesised:

* ``tolerated`` ``delta*`` and ``refuted``: the largest bound ``|i - i_hat| <= delta`` per wheel
  for which ``E(P)`` is certified invariant, and the smallest at which a counterexample was
  found (inf if none); the true tolerance lies in between;
* ``analysis``: the :class:`~slipbench.design.robust.SlipAnalysis` at one reporting bound
  ``delta_a`` (invariance, ultimate level ``r^2``, homogeneous ``mu'``), with ``basis`` naming
  where ``delta_a`` came from (the config key).

All of it is for the LPV model (14) with a bounded estimate error, not for the nonlinear plant
and not for an unbounded (Gaussian) error; see docs/guide/synthesis.md, "What the certificate
guarantees under slip-estimation error".  This module turns the figures into the certificate group's
attributes (:meth:`SlipTolerance.to_attrs`, read back by :meth:`SlipTolerance.from_attrs`),
JSON (non-finite numbers as null), information rows of the certificate table and one line of
text; it computes nothing but :func:`slip_tolerance`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from numpy.typing import ArrayLike

from slipbench.design import robust
from slipbench.design.certificate import Check
from slipbench.design.spec import DesignSpec

__all__ = ["ATTRS", "SCOPE", "SlipTolerance", "slip_tolerance"]

#: Prefix of the :class:`~slipbench.design.robust.SlipAnalysis` attributes in the group.
_PREFIX = "slip_analysis_"
#: The attributes a design's ``certificate`` group carries (absent in artefacts written before).
ATTRS = (
    "slip_error_tolerated",
    "slip_error_refuted",
    "slip_error_basis",
    *(
        _PREFIX + k
        for k in (
            "slip_error",
            "cover_boxes",
            "invariant",
            "refuted",
            "worst_gain",
            "ultimate_level",
            "mu_homogeneous",
        )
    ),
)


#: What the figures are a guarantee for, in words (printed and exported beside them).
SCOPE = (
    "for the LPV model (14) with a bounded estimate error |i - i_hat| <= delta per wheel; "
    "not for the nonlinear plant, nor for an unbounded (Gaussian) error"
)


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class SlipTolerance:
    """The slip-estimate error a design tolerates, and its analysis at a reporting bound.

    Attributes
    ----------
    tolerated : float
        ``delta*`` [-]: ``E(P)`` is certified invariant for every ``|i - i_hat| <= delta*``.
    refuted : float
        Smallest bound [-] at which a counterexample to the invariance was found (inf if none).
    analysis : SlipAnalysis
        At the reporting bound ``analysis.delta``.
    basis : str
        The config key ``analysis.delta`` was taken from.
    """

    tolerated: float
    refuted: float
    analysis: robust.SlipAnalysis
    basis: str

    def to_attrs(self) -> dict[str, float | int | bool | str]:
        """The attributes of :data:`ATTRS` (stored beside the certificate's)."""
        out: dict[str, float | int | bool | str] = {
            "slip_error_tolerated": float(self.tolerated),
            "slip_error_refuted": float(self.refuted),
            "slip_error_basis": self.basis,
        }
        out.update({_PREFIX + k: v for k, v in self.analysis.to_attrs().items()})
        return out

    @classmethod
    def from_attrs(cls, attrs: Mapping) -> SlipTolerance | None:
        """The figures of a stored certificate group; None when it has none (an artefact
        written before they were stored).

        Raises
        ------
        ValueError
            When only some of :data:`ATTRS` are there, or one is not a number of its kind.
        """
        present = [k for k in ATTRS if k in attrs]
        if not present:
            return None
        if len(present) != len(ATTRS):
            missing = ", ".join(k for k in ATTRS if k not in attrs)
            msg = f"the slip-estimate error figures are incomplete (missing {missing})"
            raise ValueError(msg)
        a = {k[len(_PREFIX) :]: attrs[k] for k in ATTRS if k.startswith(_PREFIX)}
        basis = attrs["slip_error_basis"]
        analysis = robust.SlipAnalysis(
            delta=float(a["slip_error"]),
            boxes=int(a["cover_boxes"]),
            invariant=bool(a["invariant"]),
            refuted=bool(a["refuted"]),
            worst_gain=float(a["worst_gain"]),
            ultimate_level=float(a["ultimate_level"]),
            mu_homogeneous=float(a["mu_homogeneous"]),
        )
        return cls(
            float(attrs["slip_error_tolerated"]),
            float(attrs["slip_error_refuted"]),
            analysis,
            basis.decode() if isinstance(basis, bytes) else str(basis),
        )

    def to_json(self) -> dict[str, float | int | bool | str | None]:
        """A flat JSON mapping; non-finite numbers (no counterexample, not invariant) are null."""
        a = self.analysis
        return {
            "slip_error_tolerated": _finite(self.tolerated),
            "slip_error_refuted": _finite(self.refuted),
            "analysis_slip_error": _finite(a.delta),
            "analysis_basis": self.basis,
            "invariant": bool(a.invariant),
            "refuted": bool(a.refuted),
            "worst_gain": _finite(a.worst_gain),
            "ultimate_level": _finite(a.ultimate_level),
            "mu_homogeneous": _finite(a.mu_homogeneous),
            "cover_boxes": int(a.boxes),
        }

    def verdict(self) -> str:
        """What holds at the reporting bound, in a few words."""
        a = self.analysis
        if a.invariant:
            return (
                f"E(P) invariant, ultimate level r^2 = {a.ultimate_level:.4g}, "
                f"mu' = {a.mu_homogeneous:.4g}"
            )
        why = "refuted by a counterexample" if a.refuted else "undecided at the depth limit"
        return f"E(P) not certified invariant ({why}), mu' = {a.mu_homogeneous:.4g}"

    def refuted_text(self) -> str:
        if math.isfinite(self.refuted):
            return f"refuted at {self.refuted:.4g}"
        return "no counterexample found"

    def line(self) -> str:
        """One line of text: ``delta*``, its bracket and the verdict at the reporting bound
        (what it is a guarantee for is :data:`SCOPE`)."""
        return (
            f"slip-estimate error tolerated: delta* = {self.tolerated:.4g} "
            f"({self.refuted_text()}); at delta_a = {self.analysis.delta:.4g} ({self.basis}): "
            f"{self.verdict()}"
        )

    def checks(self) -> tuple[Check, ...]:
        """Information rows (``passed`` None) for the printed certificate table."""
        a = self.analysis
        d = f"{a.delta:.3g}"
        refuted = f"{self.refuted:.4g}" if math.isfinite(self.refuted) else "none"
        return (
            Check("slip error tolerated [-]", f"{self.tolerated:.4g}", "delta*, LPV (14)", None),
            Check("slip error refuted at [-]", refuted, "counterexample", None),
            Check(
                f"E(P) at delta_a = {d}",
                "invariant" if a.invariant else ("refuted" if a.refuted else "undecided"),
                f"from {self.basis.rsplit('.', 1)[-1]}",
                None,
            ),
            Check(f"r^2 at delta_a = {d}", f"{a.ultimate_level:.4g}", "ultimate level", None),
            Check(f"mu' at delta_a = {d}", f"{a.mu_homogeneous:.4g}", "homogeneous decrease", None),
        )


def slip_tolerance(
    spec: DesignSpec, P: ArrayLike, gains: ArrayLike, delta: float, basis: str
) -> SlipTolerance:
    """Analyse ``(P, K_j)``: ``delta*`` with its refuted bracket, and the analysis at ``delta``.

    Parameters
    ----------
    spec : DesignSpec
        The design data the gains were certified for.
    P : (3, 3) array
    gains : (16, 2, 3) array
    delta : float
        The reporting bound ``delta_a`` [-], finite and ``>= 0``.
    basis : str
        Where ``delta`` came from (stored with it).
    """
    tolerated, refuted = robust.slip_error_bounds(spec, P, gains)
    return SlipTolerance(tolerated, refuted, robust.analyse(spec, P, gains, delta), basis)
