"""The design specification: the numbers problem (40) is built from, checked for meaning.

:class:`DesignSpec` is the math-level view of a config's ``robot``, ``sample_time`` and
``design`` sections (numpy arrays, no YAML).  :meth:`DesignSpec.from_config` refuses designs that
cannot be meaningful *before* any solve, each with a one-line reason naming the key and numbers.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from slipbench.design import model
from slipbench.errors import DesignRefused

__all__ = ["DesignSpec", "eta_bar", "matrix_sqrt", "slip_range_reasons"]


#: The largest length [m], speed [m/s] or time [s] a design accepts.
MAX_MAGNITUDE = 1e6
#: The largest entry of the weights Q and R.
MAX_WEIGHT = 1e12


def eta_bar(max_wheel_speed: float, v_ref_hi: float, slip_hi: float) -> float:
    """The worst-case input headroom of (32): ``v^M - v_ref^M / (1 - i^M)`` [m/s].

    This is the smallest ``eta_gamma = v^M - d_gamma`` over Gamma.  When it is ``<= 0`` the
    reference alone already needs a wheel faster than ``v^M``; (35) squares it, which would
    silently turn this impossible bound into a feasible one, so such designs are refused.
    """
    return float(max_wheel_speed - v_ref_hi / (1.0 - slip_hi))


def slip_range_reasons(lo: float, hi: float) -> list[str]:
    """Why ``design.slip = [lo, hi]`` cannot be a design range (empty when it can).

    Every step of the design and of the law needs ``1 - i > 0`` on Gamma, i.e. ``hi < 1``,
    and nothing of ``lo`` but ``lo <= hi``: a range containing 0, and a braking range
    (``lo < 0``: the ground faster than the rim, ``v_ground = (1 - i) v_rim > v_rim``), are
    designs like any other.  Step by step:

    1. ``A_gamma`` (14): ``alpha_r = (v_r^ref (1 - i_r) - v_l^ref (1 - i_l)) / b`` is affine in
       each coordinate of gamma whatever the sign of ``i``, so the multilinear weights of
       :mod:`~slipbench.design.scheduling` give ``A_gamma = sum_j lambda_j A_j`` on any box,
       and (25) at the 16 vertices gives (46) on all of Gamma (the Appendix's (48)).
    2. Controllability: with ``A = I + T_m F`` and ``B_d = T_m G``,
       ``[G, F G]`` spans ``e_1, e_3`` and ``(-alpha e_2, c e_2)``, ``c = (v_r^ref + v_l^ref)/2``:
       rank 3 for every ``v_ref > 0`` whatever the slip (the paper's ``0 <= i`` is not needed).
    3. The wheel map (15)(16) divides by ``1 - i``: it needs ``i != 1``, and ``1 - i > 0`` for
       a wheel to turn the way the virtual input asks.
    4. The input bound (26)-(35): for ``1 - i_w > 0``,
       ``v_w = (v_w^ref - c_w u) / (1 - i_w) <= v^M`` is ``v_w^ref - c_w u <= v^M (1 - i_w)``,
       affine in each coordinate of gamma; ``d_w = v_w^ref / (1 - i_w)`` grows with ``v_w^ref``
       and with ``i_w`` (``v_ref > 0``), so ``eta_bar = v^M - v_ref^M / (1 - i^M)`` is the
       smallest ``eta_j`` and (35) at vertex ``j``, ``|c_w K_j e| <= (1 - i_j) eta_bar`` on E(P),
       gives the bound on Gamma with the multilinear ``K(gamma)``.  The lower margin
       ``v_ref^lo / (1 - i^lo) - v^m`` is the smallest ``d_w - v^m`` the same way (below
       ``v_ref^lo - v^m`` when ``i^lo < 0``: a braking wheel turns slower than the reference).
    5. Under an estimate error (:mod:`~slipbench.design.robust`), ``eps = (i - i_hat) /
       (1 - i_hat)`` needs ``1 - i_hat > 0`` only.

    Parameters
    ----------
    lo, hi : float
        The bounds of both slips [-].

    Returns
    -------
    list of str
        One line per reason, naming ``design.slip`` and the numbers.
    """
    out = []
    if lo > hi:
        out.append(f"design.slip: lo {lo:g} > hi {hi:g}")
    if hi >= 1:
        out.append(
            f"design.slip: hi must be < 1 (slip 1 means no traction; the law (15)(16) and the "
            f"input bound (35) divide by 1 - i), found {hi:g}"
        )
    return out


def matrix_sqrt(M: NDArray) -> NDArray:
    """Symmetric PSD square root via the eigendecomposition (negative round-off clipped)."""
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


@dataclass(frozen=True, eq=False)
class DesignSpec:
    """The data of problem (40).

    Attributes
    ----------
    wheel_base : float
        b [m].
    max_wheel_speed : float
        v^M [m/s].
    sample_time : float
        T_m [s].
    v_ref_bounds, slip_bounds : (2,) arrays
        ``[lo, hi]`` of both reference wheel speeds [m/s] and both slips [-].
    error_max : (3,) array
        State box of (37) [m, m, rad].
    performance_box : (3,) array
        Half-widths of Psi (39) [m, m, rad].
    Q : (3, 3) array, R : (2, 2) array
        Weights of the guaranteed cost (19).
    model : {"paper", "jacobian"}
        Which linearisation gives ``A_gamma`` (see :func:`slipbench.design.model.alpha`).
    formulation : {"delta", "shift"}
        How (25) is handed to the solver (see :mod:`slipbench.design.synthesis`); the same
        feasible set and mu either way.
    input_bounds : {"upper", "both"}
        Whether (35) also bounds the wheel commands from below by ``min_wheel_speed``.
    min_wheel_speed : float
        Lowest wheel speed allowed [m/s] (certified with ``input_bounds="both"``).
    slip_estimate_error : float
        ``delta``: the bound on ``|i_w - i_hat_w|`` the design must tolerate [-]; 0 (the paper)
        for a law that knows the slip exactly, > 0 for the robust problem (40) of
        :mod:`slipbench.design.synthesis` (see :mod:`slipbench.design.robust`).
    """

    wheel_base: float
    max_wheel_speed: float
    sample_time: float
    v_ref_bounds: NDArray
    slip_bounds: NDArray
    error_max: NDArray
    performance_box: NDArray
    Q: NDArray
    R: NDArray
    model: model.ModelKind = "paper"
    formulation: str = "delta"
    input_bounds: str = "upper"
    min_wheel_speed: float = 0.0
    slip_estimate_error: float = 0.0
    vertices: NDArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("v_ref_bounds", "slip_bounds", "error_max", "performance_box", "Q", "R"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        verts = model.gamma_vertices(self.v_ref_bounds, self.slip_bounds)
        verts.setflags(write=False)
        object.__setattr__(self, "vertices", verts)

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_config(cls, config) -> DesignSpec:
        """Build and check the spec of a validated :class:`slipbench.config.schema.Config`.

        Raises
        ------
        DesignRefused
            With a one-line reason, for the first meaningless quantity found.
        """
        d = config.design
        spec = cls(
            wheel_base=config.robot.wheel_base,
            max_wheel_speed=config.robot.max_wheel_speed,
            sample_time=config.sample_time,
            v_ref_bounds=d.wheel_speed_ref,
            slip_bounds=d.slip,
            error_max=d.error_max,
            performance_box=d.performance_box,
            Q=d.Q,
            R=d.R,
            model=d.model,
            formulation=d.formulation,
            input_bounds=d.input_bounds,
            min_wheel_speed=config.robot.min_wheel_speed,
            slip_estimate_error=d.slip_estimate_error,
        )
        spec.check()
        return spec

    def check(self) -> None:
        """Refuse a design that cannot be meaningful; see :class:`DesignRefused`."""
        reasons, eta_refused = self._refusals()
        if reasons:
            raise DesignRefused(reasons[0], eta_bar=self.eta_bar if eta_refused else None)

    def refusals(self) -> list[str]:
        """Every reason this design is meaningless, most basic first (empty when it is fine)."""
        return self._refusals()[0]

    def _refusals(self) -> tuple[list[str], bool]:
        """The reasons, and whether the only one is eta_bar <= 0 (checked last, alone)."""
        out: list[str] = self._magnitudes()
        if out:  # later checks would overflow
            return out, False
        positive = {
            "robot.wheel_base": self.wheel_base,
            "robot.max_wheel_speed": self.max_wheel_speed,
            "sample_time": self.sample_time,
        }
        out += [f"{k} must be > 0, found {v:g}" for k, v in positive.items() if not v > 0]
        lo, hi = self.v_ref_bounds
        if lo > hi:
            out.append(f"design.wheel_speed_ref: lo {lo:g} > hi {hi:g}")
        if lo <= 0:
            out.append(
                f"design.wheel_speed_ref: lo must be > 0 (the reference robot drives forward "
                f"and the LPV model is controllable only for v_ref > 0), found {lo:g}"
            )
        out += slip_range_reasons(*self.slip_bounds)
        for key, box in (("error_max", self.error_max), ("performance_box", self.performance_box)):
            if np.any(box <= 0):
                out.append(f"design.{key} must be > 0 in every entry, found {_fmt(box)}")
        if np.any(self.performance_box > self.error_max):
            out.append(
                f"design.performance_box {_fmt(self.performance_box)} is not inside the state box "
                f"design.error_max {_fmt(self.error_max)}"
            )
        out += self._delta_reasons()
        out += _definiteness("design.Q", self.Q, strict=False)
        out += _definiteness("design.R", self.R, strict=True)
        if not out and (eta := self._eta_reason()):
            return [eta], True
        if not out and (low := self._lower_reason()):
            return [low], False
        return out, False

    def _magnitudes(self) -> list[str]:
        """Numbers beyond :data:`MAX_MAGNITUDE` (lengths, speeds, times; :data:`MAX_WEIGHT` for
        the weights Q, R): the LMIs and the simulation would overflow long before."""
        out = []
        groups = {
            "robot.wheel_base": (self.wheel_base, MAX_MAGNITUDE),
            "robot.max_wheel_speed": (self.max_wheel_speed, MAX_MAGNITUDE),
            "robot.min_wheel_speed": (self.min_wheel_speed, MAX_MAGNITUDE),
            "sample_time": (self.sample_time, MAX_MAGNITUDE),
            "design.wheel_speed_ref": (self.v_ref_bounds, MAX_MAGNITUDE),
            "design.slip": (self.slip_bounds, MAX_MAGNITUDE),
            "design.error_max": (self.error_max, MAX_MAGNITUDE),
            "design.performance_box": (self.performance_box, MAX_MAGNITUDE),
            "design.Q": (self.Q, MAX_WEIGHT),
            "design.R": (self.R, MAX_WEIGHT),
        }
        for key, (value, bound) in groups.items():
            worst = float(np.max(np.abs(np.asarray(value, dtype=float))))
            if not worst <= bound:
                out.append(f"{key}: {worst:g} is beyond the sane range (|value| <= {bound:g})")
        return out

    def _delta_reasons(self) -> list[str]:
        """``design.slip_estimate_error`` must be finite, >= 0 and below the slip range's width
        (a bound at the width admits every estimate in the range: nothing is known)."""
        delta = float(self.slip_estimate_error)
        key = "design.slip_estimate_error"
        if not np.isfinite(delta) or delta < 0:
            return [f"{key} must be a finite number >= 0, found {delta:g}"]
        width = float(self.slip_bounds[1] - self.slip_bounds[0])
        if delta > 0 and not delta < width:
            return [
                f"{key} {delta:g} must be below the width of design.slip, hi - lo = {width:g} "
                f"(a bound at the width admits every estimate in the range)"
            ]
        return []

    @property
    def robust(self) -> bool:
        """Whether the design must tolerate a slip-estimate error (``slip_estimate_error > 0``)."""
        return bool(self.slip_estimate_error > 0)

    def _lower_reason(self) -> str | None:
        """The refusal for a lower margin <= 0 with ``input_bounds="both"``."""
        if self.input_bounds != "both":
            return None
        low = self.eta_lower
        if low > 0:
            return None
        return (
            f"design.input_bounds both: the lower margin v_ref^lo/(1 - i^lo) - "
            f"robot.min_wheel_speed = {self.v_ref_bounds[0]:g}/(1 - {self.slip_bounds[0]:g}) - "
            f"{self.min_wheel_speed:g} = {low:.4g} <= 0: the reference alone needs wheel speeds "
            f"below the minimum (lower robot.min_wheel_speed below "
            f"{self.v_ref_bounds[0] / (1 - self.slip_bounds[0]):g} or raise the lower bound of "
            f"design.wheel_speed_ref)"
        )

    def _eta_reason(self) -> str | None:
        """The refusal for eta_bar <= 0 (None when eta_bar > 0); call with slip hi < 1."""
        eb = self.eta_bar
        if eb > 0:
            return None
        return (
            f"eta_bar = v^M - v_ref^M/(1 - i^M) = {self.max_wheel_speed:g} - "
            f"{self.v_ref_bounds[1]:g}/(1 - {self.slip_bounds[1]:g}) = {eb:.4g} <= 0: the "
            f"reference alone needs wheel speeds above v^M under the largest slip "
            f"(the paper's (35) squares eta_bar and would hide this)"
        )

    # ------------------------------------------------------------------ derived data

    @property
    def eta_bar(self) -> float:
        """Worst-case input headroom ``v^M - v_ref^M / (1 - i^M)`` of (32) [m/s]."""
        return eta_bar(self.max_wheel_speed, self.v_ref_bounds[1], self.slip_bounds[1])

    @property
    def eta_lower(self) -> float:
        """Worst-case headroom above the lowest wheel speed,
        ``v_ref^lo / (1 - i^lo) - min_wheel_speed`` [m/s] (the smallest nominal wheel speed
        ``d_gamma`` over Gamma minus the bound)."""
        lo = self.v_ref_bounds[0] / (1.0 - self.slip_bounds[0])
        return float(lo - self.min_wheel_speed)

    @property
    def input_margin(self) -> float:
        """The margin (35) is built with: ``eta_bar``, or ``min(eta_bar, eta_lower)`` when the
        lower bound is imposed too (the same LMI with the smaller margin covers both) [m/s]."""
        if self.input_bounds == "both":
            return min(self.eta_bar, self.eta_lower)
        return self.eta_bar

    @property
    def B(self) -> NDArray:
        """``B_d`` of (14), shape (3, 2)."""
        return model.lpv_B(self.sample_time)

    def F(self, gamma) -> NDArray:
        """``F_gamma = (A_gamma - I) / T_m`` for ``gamma`` (..., 4); shape (..., 3, 3) [1/s]."""
        return model.lpv_F(gamma, self.wheel_base, self.model)

    def A(self, gamma) -> NDArray:
        """``A_gamma`` of (14) for ``gamma`` of shape (..., 4); shape (..., 3, 3)."""
        return model.lpv_A(gamma, self.wheel_base, self.sample_time, self.model)

    def input_map(self, gamma) -> tuple[NDArray, NDArray]:
        """``(C_gamma, d_gamma)`` of (27) for both wheels, see :func:`~.model.input_map`."""
        return model.input_map(gamma, self.wheel_base)

    @property
    def performance_vertices(self) -> NDArray:
        """The 8 vertices of Psi, shape (8, 3)."""
        h = self.performance_box
        return np.array(list(itertools.product(*[(-x, x) for x in h])), dtype=float)

    @property
    def gamma_lo(self) -> NDArray:
        """Lower corner of Gamma, (4,)."""
        return self.vertices[0]

    @property
    def gamma_hi(self) -> NDArray:
        """Upper corner of Gamma, (4,)."""
        return self.vertices[-1]


def _fmt(x) -> str:
    return "[" + ", ".join(f"{v:g}" for v in np.ravel(x)) + "]"


def _definiteness(key: str, M: NDArray, *, strict: bool) -> list[str]:
    if not np.allclose(M, M.T, rtol=1e-12, atol=1e-12):
        return [f"{key} must be symmetric, found {_fmt(M)}"]
    w = np.linalg.eigvalsh(M)
    tol = 1e-12 * max(1.0, float(np.abs(w).max()))
    if strict and w.min() <= tol:
        return [f"{key} must be positive definite, found smallest eigenvalue {w.min():.4g}"]
    if not strict and w.min() < -tol:
        return [f"{key} must be positive semidefinite, found smallest eigenvalue {w.min():.4g}"]
    return []
