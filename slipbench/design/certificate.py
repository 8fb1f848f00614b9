"""An a-posteriori certificate of a synthesised design, independent of cvxpy.

The solver's answer ``(P, mu, K_j)`` is re-checked with numpy alone against the *claims* the
design makes, not against the LMIs the solver saw:

1. ``P`` is symmetric positive definite.
2. The Lyapunov / guaranteed-cost inequality (21),
   ``L = Acl' (mu P) Acl - mu P + Q + K' R K <= 0`` with ``Acl = A_gamma + B_d K``, at every vertex
   of Gamma with ``K = K_j``, and at seeded interior points of Gamma with the gain
   ``K(gamma) = sum_j lambda_j(gamma) K_j`` that the on-line law uses (multilinear weights).
   ``A_gamma`` is evaluated from the model at gamma, not interpolated.  ``L`` is computed in the
   delta form ``Acl = I + T_m Fcl``, ``Fcl = F_gamma + G K``:
   ``L = T_m mu (Fcl' P + P Fcl + T_m Fcl' P Fcl) + Q + K' R K``, the same matrix without the
   cancellation of ``Acl' mu P Acl - mu P`` (two O(1) terms whose difference is O(T_m)), so its
   round-off does not grow as T_m shrinks.
3. The spectral radius of ``Acl`` is below one at every vertex and sample.
4. The input margin ``eta_w(gamma) - max_{e in E(P)} C_w(gamma) K(gamma) e`` for both wheels
   ``w`` at every vertex and sample, with ``eta_w = v^M - d_w(gamma)`` and the maximum
   ``sqrt(C_w K P^-1 K' C_w')`` of (30): no point of the ellipsoid commands a wheel above v^M.
5. The state margin ``1 - sqrt((P^-1)_ii) / e_i^M`` of (37), as a fraction of the box.
6. The largest ``psi' P psi`` over the vertices of Psi, which must be <= 1 (39).

Tolerances
----------
Interior-point solvers return LMIs satisfied to a relative accuracy of about 1e-8, so a tight
constraint may be violated by round-off.  A check passes when its violation is below:

* Lyapunov: the printed residual is ``r = lambda_max(L) / ||Q + K' R K||_2`` (per point, with
  that point's K), and the check is ``r <= LYAPUNOV_RTOL``.  What it guarantees:
  ``Delta V <= -(e'Qe + u'Ru) + r ||Q + K'RK|| |e|^2``, i.e. the cost bound holds with Q replaced
  by ``Q - r ||Q + K'RK|| I``, and the decrease of V is strict when
  ``r ||Q + K'RK|| < lambda_min(Q)``.  The reference is the stage cost, which does not depend on
  T_m, so the tolerance means the same at every sample time (an earlier version divided by
  ``||mu P||``, which grows as T_m shrinks and so loosened the check).  With a singular Q,
  strictness rests on the spectral-radius check instead.
* margins: ``>= -MARGIN_RTOL`` relative to v^M (input) or to the box (state), and
  ``psi' P psi <= 1 + MARGIN_RTOL``.

Under a slip-estimate error (``design.slip_estimate_error = delta > 0``)
------------------------------------------------------------------------
The law is scheduled on an estimate ``i_hat`` with ``|i - i_hat| <= delta``; the closed loop is
``e+ = Acl(theta) e + w(theta)`` (:mod:`slipbench.design.robust`).  Rows 2 and 3 stay (exact
estimates are part of the set) and rows 4-6 are unchanged (the command depends on the estimate
only, inside Gamma).  Four rows are added, each on two sets of ``theta``: the vertices of the
cover that :func:`~slipbench.design.robust.check_invariance` refines (sound: the conditions
hold on a box when they hold at its vertices) and :data:`DENSE_SAMPLES` seeded points of the
true set (:func:`~slipbench.design.robust.true_set_samples`, an independent look):

7. invariance of ``E(P)``: the exact worst ``max_{E(P)} V(e+)`` must be <= ``1 +
   INVARIANCE_RTOL`` (:data:`slipbench.design.robust.INVARIANCE_RTOL`);
8. the homogeneous decrease: the smallest ``mu'`` with ``mu' (P - Acl' P Acl) >= Q + K' R K``
   must be <= ``mu (1 + ROBUST_MU_RTOL)``.

These rules are written once, in :meth:`Certificate.checks`: :func:`certify` derives ``passed``
and ``failures`` from its rows, and the CLI prints the same rows, so a printed verdict cannot
contradict ``passed``.  A figure that is NaN fails its rule.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from slipbench.design import robust
from slipbench.design.model import LPV_G
from slipbench.design.scheduling import blend, multilinear_weights
from slipbench.design.spec import DesignSpec

__all__ = [
    "FIGURES",
    "INTERIOR_SAMPLES",
    "LYAPUNOV_RTOL",
    "MARGIN_RTOL",
    "Certificate",
    "Check",
    "certify",
]

#: The certificate's figures that tables and exports report, in this order.
FIGURES = (
    "lyapunov_vertex_max_eig",
    "lyapunov_interior_max_eig",
    "spectral_radius_max",
    "input_margin_min",
    "state_margin_min",
    "performance_max_level",
)
LYAPUNOV_RTOL = 1e-6
MARGIN_RTOL = 1e-6
INTERIOR_SAMPLES = 2000
CERTIFICATE_SEED = 20_240_613
#: Points of the true set the robust rows check besides the cover's vertices.
DENSE_SAMPLES = 20_000
#: The homogeneous ``mu'`` of a robust design may exceed its ``mu`` by this fraction (solver
#: accuracy; the LMI (a) is tight at the optimum).
ROBUST_MU_RTOL = 1e-6


class Check(NamedTuple):
    """One row of the certificate: a figure, the rule it must meet and the verdict.

    Attributes
    ----------
    label : str
        What is checked, with its unit (e.g. ``input margin [m/s]``).
    value : str
        The figure as printed.
    rule : str
        The rule as printed (e.g. ``>= 0``; the tolerance is in the module docstring).
    passed : bool or None
        The verdict; None for a figure given for information only (not a claim of the design).
    failure : str
        The line :attr:`Certificate.failures` carries when the rule fails ('' for information).
    """

    label: str
    value: str
    rule: str
    passed: bool | None
    failure: str = ""


@dataclass(frozen=True)
class Certificate:
    """Outcome of :func:`certify`; every figure is computed with numpy from (P, mu, K_j).

    Attributes
    ----------
    passed : bool
        All checks hold within tolerance.
    lyapunov_vertex_max_eig, lyapunov_interior_max_eig : float
        ``max lambda_max(L) / ||Q + K'RK||_2`` over vertices and over interior samples [-];
        must be <= ``LYAPUNOV_RTOL``.
    spectral_radius_max : float
        Largest spectral radius of ``A_gamma + B_d K(gamma)`` over vertices and samples [-].
    input_margin_min : float
        Smallest input margin over vertices, samples and wheels [m/s]; must be >= 0 (tolerance).
    input_lower_margin_min : float
        Smallest ``min_{e in E(P)} v_w - min_wheel_speed`` over vertices, samples and wheels
        [m/s].  With ``input_bounds="both"`` it must be >= 0 (tolerance); with ``"upper"`` (the
        paper, footnote 1) it is information only: negative means some point of the ellipsoid
        commands a wheel below the minimum (backwards when it is 0), which the plant's
        saturation at 0 clips.
    state_margin_min : float
        ``min_i 1 - sqrt((P^-1)_ii) / e_i^M`` [-]; must be >= 0 (tolerance).
    performance_max_level : float
        ``max psi' P psi`` over the vertices of Psi [-]; must be <= 1 (tolerance).
    min_eig_P : float
        Smallest eigenvalue of P.
    interior_samples : int
        Number of seeded interior points of Gamma checked (vertices come on top).
    failures : tuple of str
        One line per failed check.
    max_wheel_speed, min_wheel_speed : float
        v^M and the lowest wheel speed of the design [m/s] (the scale of the input rules).
    input_bounds : {"upper", "both"}
        Whether the lower input bound is a claim of the design (``both``) or information.
    slip_estimate_error : float
        ``delta`` the design claims to tolerate [-]; 0: no robust rows, and the ``robust_*``
        figures below are NaN.
    robust_boxes : int
        Boxes of the refined cover the robust rows were checked on.
    robust_worst_gain, robust_dense_gain : float
        Largest ``max_{E(P)} V(e+)`` over the cover's vertices and over the dense samples [-].
    robust_mu_cover, robust_dense_mu : float
        Homogeneous ``mu'`` over the cover's vertices and over the dense samples.
    robust_dense_samples : int
        Number of dense samples of the true set.
    """

    passed: bool
    lyapunov_vertex_max_eig: float
    lyapunov_interior_max_eig: float
    spectral_radius_max: float
    input_margin_min: float
    input_lower_margin_min: float
    state_margin_min: float
    performance_max_level: float
    min_eig_P: float
    interior_samples: int
    failures: tuple[str, ...] = ()
    max_wheel_speed: float = field(kw_only=True, repr=False)
    min_wheel_speed: float = field(kw_only=True, repr=False)
    input_bounds: str = field(kw_only=True, repr=False)
    slip_estimate_error: float = field(default=0.0, kw_only=True)
    robust_boxes: int = field(default=0, kw_only=True, repr=False)
    robust_worst_gain: float = field(default=float("nan"), kw_only=True, repr=False)
    robust_dense_gain: float = field(default=float("nan"), kw_only=True, repr=False)
    robust_mu_cover: float = field(default=float("nan"), kw_only=True, repr=False)
    robust_dense_mu: float = field(default=float("nan"), kw_only=True, repr=False)
    robust_dense_samples: int = field(default=0, kw_only=True, repr=False)
    #: the design's mu (the scale of the robust mu rows)
    mu: float = field(default=float("nan"), kw_only=True, repr=False)

    def checks(self) -> tuple[Check, ...]:
        """The rules of the certificate, one row each, in the order they are printed.

        This is the one place of the pass/fail rules: :func:`certify` sets ``passed`` and
        ``failures`` from these rows (plus the preconditions on P and mu, which have no row).
        """
        lv, li = self.lyapunov_vertex_max_eig, self.lyapunov_interior_max_eig
        rho, im, lm = self.spectral_radius_max, self.input_margin_min, self.input_lower_margin_min
        sm, pl = self.state_margin_min, self.performance_max_level
        v_tol = MARGIN_RTOL * self.max_wheel_speed
        lyap_rule = f"<= {LYAPUNOV_RTOL:g} (rel.)"
        rows = [
            Check(
                "Lyapunov (21), 16 vertices",
                f"{lv:.2e}",
                lyap_rule,
                lv <= LYAPUNOV_RTOL,
                f"Lyapunov inequality (21) violated at a vertex: lambda_max(L)/||Q + K'RK|| "
                f"= {lv:.3e} > {LYAPUNOV_RTOL:g}",
            ),
            Check(
                f"Lyapunov (21), {self.interior_samples} interior",
                f"{li:.2e}",
                lyap_rule,
                li <= LYAPUNOV_RTOL,
                f"Lyapunov inequality (21) violated inside Gamma with K(gamma): "
                f"lambda_max(L)/||Q + K'RK|| = {li:.3e} > {LYAPUNOV_RTOL:g}",
            ),
            Check(
                "spectral radius A+BK",
                f"{rho:.6f}",
                "< 1",
                rho < 1.0,
                f"closed loop not Schur stable: spectral radius {rho:.6f} >= 1",
            ),
            Check(
                "input margin [m/s]",
                f"{im:.4f}",
                ">= 0",
                im >= -v_tol,
                f"input bound violated on the ellipsoid: margin {im:.3e} m/s < 0",
            ),
            Check(
                "state margin [box frac.]",
                f"{sm:.4f}",
                ">= 0",
                sm >= -MARGIN_RTOL,
                f"state box (37) violated by the ellipsoid: margin {sm:.3e} < 0",
            ),
            Check(
                "max psi'P psi over Psi",
                f"{pl:.6f}",
                "<= 1",
                pl <= 1.0 + MARGIN_RTOL,
                f"performance region Psi not inside the ellipsoid: max psi'P psi = {pl:.6f} > 1",
            ),
        ]
        if self.input_bounds == "both":
            rows.append(
                Check(
                    "lower input margin [m/s]",
                    f"{lm:.4f}",
                    ">= 0",
                    lm >= -v_tol,
                    f"lower input bound violated on the ellipsoid: margin {lm:.3e} m/s < 0 "
                    f"(wheel speeds below robot.min_wheel_speed {self.min_wheel_speed:g})",
                )
            )
        else:
            rows.append(Check("lowest wheel speed [m/s]", f"{lm:.4f}", "not imposed by (40)", None))
        if self.slip_estimate_error > 0:
            rows += self._robust_checks()
        return tuple(rows)

    def _robust_checks(self) -> list[Check]:
        """Rows 7 and 8 of the module docstring, on the cover and on the dense samples."""
        d, n, boxes = self.slip_estimate_error, self.robust_dense_samples, self.robust_boxes
        g_tol, mu_max = 1.0 + robust.INVARIANCE_RTOL, self.mu * (1.0 + ROBUST_MU_RTOL)
        rows = []
        for where, gain, mu in (
            (f"{boxes} boxes", self.robust_worst_gain, self.robust_mu_cover),
            (f"{n} pts", self.robust_dense_gain, self.robust_dense_mu),
        ):
            rows.append(
                Check(
                    f"E(P) invariant, {where}",
                    f"{gain:.9f}",
                    f"<= 1 (|i-i^| <= {d:g})",
                    gain <= g_tol,
                    f"E(P) not certified invariant under slip-estimate errors up to {d:g} "
                    f"({where}): max V(e+) over E(P) = {gain:.9g} > 1",
                )
            )
            rows.append(
                Check(
                    f"homogeneous mu', {where}",
                    f"{mu:.6g}",
                    f"<= mu (|i-i^| <= {d:g})",
                    mu <= mu_max,
                    f"homogeneous decrease fails under slip-estimate errors up to {d:g} "
                    f"({where}): mu' = {mu:.6g} > mu = {self.mu:.6g}",
                )
            )
        return rows

    def to_attrs(self) -> dict[str, float | int | bool | str]:
        """Flat mapping for storage (HDF5 attributes, JSON)."""
        out: dict[str, float | int | bool | str] = {
            "passed": bool(self.passed),
            "lyapunov_vertex_max_eig": self.lyapunov_vertex_max_eig,
            "lyapunov_interior_max_eig": self.lyapunov_interior_max_eig,
            "spectral_radius_max": self.spectral_radius_max,
            "input_margin_min": self.input_margin_min,
            "input_lower_margin_min": self.input_lower_margin_min,
            "state_margin_min": self.state_margin_min,
            "performance_max_level": self.performance_max_level,
            "min_eig_P": self.min_eig_P,
            "interior_samples": int(self.interior_samples),
            "lyapunov_rtol": LYAPUNOV_RTOL,
            "margin_rtol": MARGIN_RTOL,
            "failures": "\n".join(self.failures),
        }
        if self.slip_estimate_error > 0:  # absent at 0: the artefacts of exact slip as before
            out.update(
                slip_estimate_error=self.slip_estimate_error,
                robust_boxes=int(self.robust_boxes),
                robust_worst_gain=self.robust_worst_gain,
                robust_dense_gain=self.robust_dense_gain,
                robust_mu_cover=self.robust_mu_cover,
                robust_dense_mu=self.robust_dense_mu,
                robust_dense_samples=int(self.robust_dense_samples),
                robust_mu_rtol=ROBUST_MU_RTOL,
                invariance_rtol=robust.INVARIANCE_RTOL,
            )
        return out


def sample_gamma(spec: DesignSpec, n: int, seed: int = CERTIFICATE_SEED) -> NDArray:
    """``n`` seeded uniform points of Gamma, shape (n, 4)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(spec.gamma_lo, spec.gamma_hi, size=(n, 4))


def lyapunov_residual(spec: DesignSpec, P: NDArray, mu: float, gamma: NDArray, K: NDArray):
    """``L`` of (21) in the delta form, its reference ``||Q + K'RK||_2`` and ``Acl``, batched
    over gamma (n, 4) and K (n, 2, 3)."""
    T = spec.sample_time
    Fcl = spec.F(gamma) + LPV_G @ K
    Ft = np.swapaxes(Fcl, -1, -2)
    PF = P @ Fcl
    cost = spec.Q + np.swapaxes(K, -1, -2) @ spec.R @ K
    L = (T * mu) * (Ft @ P + PF + T * (Ft @ PF)) + cost
    L = 0.5 * (L + np.swapaxes(L, -1, -2))
    Acl = np.eye(3) + T * Fcl
    return L, np.linalg.norm(cost, 2, axis=(-2, -1)), Acl


def certify(
    spec: DesignSpec,
    P: NDArray,
    mu: float,
    gains: NDArray,
    *,
    interior_samples: int = INTERIOR_SAMPLES,
    seed: int = CERTIFICATE_SEED,
) -> Certificate:
    """Check a design ``(P, mu, K_j)`` against the claims of section 3 (see module docstring).

    Parameters
    ----------
    spec : DesignSpec
        The design data (Gamma, Q, R, bounds).
    P : (3, 3) array
        Ellipsoid / Lyapunov matrix, ``V(e) = mu e' P e``.
    mu : float
        Cost bound of (40).
    gains : (N, 2, 3) array
        Vertex gains ``K_j`` in the order of ``spec.vertices``.
    interior_samples, seed : int
        Number and seed of the interior points of Gamma.
    """
    P = np.asarray(P, dtype=float)
    gains = np.asarray(gains, dtype=float)
    failures: list[str] = []
    if gains.shape != (len(spec.vertices), 2, 3) or P.shape != (3, 3):
        msg = f"expected P (3, 3) and gains ({len(spec.vertices)}, 2, 3), found {P.shape} and "
        msg += f"{gains.shape}"
        raise ValueError(msg)
    bounds = {
        "max_wheel_speed": float(spec.max_wheel_speed),
        "min_wheel_speed": float(spec.min_wheel_speed),
        "input_bounds": spec.input_bounds,
    }
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(gains)) and np.isfinite(mu)):
        return _unchecked(
            float("nan"), interior_samples, ["P, mu or the gains contain NaN or infinity"], bounds
        )

    asym = float(np.abs(P - P.T).max() / max(np.abs(P).max(), 1e-300))
    if asym > 1e-9:
        failures.append(f"P is not symmetric (relative asymmetry {asym:.2e})")
    P = 0.5 * (P + P.T)
    min_eig_P = float(np.linalg.eigvalsh(P).min())
    if not min_eig_P > 0 or not mu > 0:
        failures.append(
            f"P must be positive definite and mu > 0, found lambda_min(P) = "
            f"{min_eig_P:.3e}, mu = {mu:.6g}"
        )
        return _unchecked(min_eig_P, interior_samples, failures, bounds)
    S = np.linalg.inv(P)
    S = 0.5 * (S + S.T)

    gamma_in = sample_gamma(spec, interior_samples, seed)
    K_in = blend(multilinear_weights(gamma_in, spec.gamma_lo, spec.gamma_hi), gains)
    gamma = np.concatenate([spec.vertices, gamma_in])
    K = np.concatenate([gains, K_in])
    L, reference, Acl = lyapunov_residual(spec, P, mu, gamma, K)
    lyap = np.linalg.eigvalsh(L)[:, -1] / reference
    n_v = len(spec.vertices)
    lyap_v, lyap_i = float(lyap[:n_v].max()), float(lyap[n_v:].max(initial=-np.inf))
    rho = float(np.abs(np.linalg.eigvals(Acl)).max())

    C, d = spec.input_map(gamma)  # (n, 2, 2), (n, 2)
    CK = C @ K  # (n, 2, 3): row w maps e to wheel w
    reach = np.sqrt(np.einsum("nwi,ij,nwj->nw", CK, S, CK))  # max_{e'Pe<=1} C_w K e, eq. (30)
    input_margin = float((spec.max_wheel_speed - d - reach).min())
    lower_margin = float((d - reach).min()) - spec.min_wheel_speed
    state_margin = float((1.0 - np.sqrt(np.diag(S)) / spec.error_max).min())
    psi = spec.performance_vertices
    perf = float(np.einsum("ni,ij,nj->n", psi, P, psi).max())

    figures = Certificate(
        passed=False,
        lyapunov_vertex_max_eig=lyap_v,
        lyapunov_interior_max_eig=lyap_i,
        spectral_radius_max=rho,
        input_margin_min=input_margin,
        input_lower_margin_min=lower_margin,
        state_margin_min=state_margin,
        performance_max_level=perf,
        min_eig_P=min_eig_P,
        interior_samples=int(interior_samples),
        **bounds,
        **(_robust_figures(spec, P, mu, gains, seed) if spec.robust else {}),
    )
    failures += [row.failure for row in figures.checks() if row.passed is False]
    return replace(figures, passed=not failures, failures=tuple(failures))


def _robust_figures(spec: DesignSpec, P: NDArray, mu: float, gains: NDArray, seed: int) -> dict:
    """The figures of rows 7 and 8 (module docstring) for ``delta = slip_estimate_error``."""
    delta = float(spec.slip_estimate_error)
    check = robust.check_invariance(spec, P, gains, delta)
    Acl, _, K = robust.closed_loop(spec, gains, check.cover.vertices(spec.v_ref_bounds))
    theta = robust.true_set_samples(spec.v_ref_bounds, spec.slip_bounds, delta, DENSE_SAMPLES, seed)
    Acl_d, w_d, K_d = robust.closed_loop(spec, gains, theta)
    return {
        "slip_estimate_error": delta,
        "robust_boxes": len(check.cover),
        "robust_worst_gain": check.worst_gain,  # > 1 + rtol unless certified
        "robust_dense_gain": float(robust.ellipsoid_gain(P, Acl_d, w_d).max()),
        "robust_mu_cover": robust.homogeneous_mu(P, Acl, K, spec.Q, spec.R),
        "robust_dense_mu": robust.homogeneous_mu(P, Acl_d, K_d, spec.Q, spec.R),
        "robust_dense_samples": DENSE_SAMPLES,
        "mu": float(mu),
    }


def _unchecked(min_eig_P: float, interior_samples: int, failures: list[str], bounds) -> Certificate:
    """A failed certificate whose figures could not be computed (NaN), with its reasons."""
    nan = float("nan")
    figures = (nan,) * 7
    return Certificate(False, *figures, min_eig_P, interior_samples, tuple(failures), **bounds)
