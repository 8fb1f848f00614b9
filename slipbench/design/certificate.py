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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slipbench.design.model import LPV_G
from slipbench.design.scheduling import blend, multilinear_weights
from slipbench.design.spec import DesignSpec

__all__ = [
    "FIGURES",
    "INTERIOR_SAMPLES",
    "LYAPUNOV_RTOL",
    "MARGIN_RTOL",
    "Certificate",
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
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(gains)) and np.isfinite(mu)):
        nan = float("nan")
        return Certificate(
            False,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            interior_samples,
            ("P, mu or the gains contain NaN or infinity",),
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
        nan = float("nan")
        return Certificate(
            False, nan, nan, nan, nan, nan, nan, nan, min_eig_P, interior_samples, tuple(failures)
        )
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

    if lyap_v > LYAPUNOV_RTOL:
        failures.append(
            f"Lyapunov inequality (21) violated at a vertex: lambda_max(L)/||Q + K'RK|| "
            f"= {lyap_v:.3e} > {LYAPUNOV_RTOL:g}"
        )
    if lyap_i > LYAPUNOV_RTOL:
        failures.append(
            f"Lyapunov inequality (21) violated inside Gamma with K(gamma): "
            f"lambda_max(L)/||Q + K'RK|| = {lyap_i:.3e} > {LYAPUNOV_RTOL:g}"
        )
    if not rho < 1.0:
        failures.append(f"closed loop not Schur stable: spectral radius {rho:.6f} >= 1")
    if input_margin < -MARGIN_RTOL * spec.max_wheel_speed:
        failures.append(f"input bound violated on the ellipsoid: margin {input_margin:.3e} m/s < 0")
    if spec.input_bounds == "both" and lower_margin < -MARGIN_RTOL * spec.max_wheel_speed:
        failures.append(
            f"lower input bound violated on the ellipsoid: margin {lower_margin:.3e} m/s < 0 "
            f"(wheel speeds below robot.min_wheel_speed {spec.min_wheel_speed:g})"
        )
    if state_margin < -MARGIN_RTOL:
        failures.append(f"state box (37) violated by the ellipsoid: margin {state_margin:.3e} < 0")
    if perf > 1.0 + MARGIN_RTOL:
        failures.append(
            f"performance region Psi not inside the ellipsoid: max psi'P psi = {perf:.6f} > 1"
        )
    return Certificate(
        passed=not failures,
        lyapunov_vertex_max_eig=lyap_v,
        lyapunov_interior_max_eig=lyap_i,
        spectral_radius_max=rho,
        input_margin_min=input_margin,
        input_lower_margin_min=lower_margin,
        state_margin_min=state_margin,
        performance_max_level=perf,
        min_eig_P=min_eig_P,
        interior_samples=int(interior_samples),
        failures=tuple(failures),
    )
