"""Problem (40): the LMIs (25), (35), (37), (39) of the vertex gains as one cvxpy problem.

:class:`Problem40` builds the cvxpy problem once, with the design data as
:class:`cvxpy.Parameter` objects (DPP), so a sweep re-solves it without recompiling;
:meth:`Problem40.solve` returns what the solver gave (:class:`SolveOutcome`), with no status
policy: the status policy, the settings ladder and the certificate are
:func:`slipbench.design.synthesis.synthesize`'s.

Decision variables: ``S = P^-1`` (3x3 symmetric), ``Y_j = K_j S`` (2x3 per vertex), ``mu``.
Constraint groups (names used in diagnostics):

* ``lyapunov`` -- (25) at every vertex of Gamma;
* ``input`` -- (35) for the right and the left wheel at every vertex;
* ``state`` -- (37);
* ``performance`` -- (39) at every vertex of Psi (the diagnosis relaxes it to a Psi shrunk
  10x: without it S = 0 would always be feasible).

Every LMI block matrix is assembled with its lower triangle the explicit transpose of its upper
triangle and passed as ``(M + M') / 2 >> 0``: cvxpy's ``>>`` on an expression it cannot prove
symmetric constrains only the symmetric part, a known trap, so symmetry is made explicit.

The two formulations of (25)
----------------------------
With ``A_j = I + T F_j`` and ``B = T G`` (:func:`slipbench.design.model.lpv_F`), (25) is, by its
Schur complement, ``S - (A_j S + B Y_j)' S^-1 (A_j S + B Y_j) - (S Q S + Y_j' R Y_j) / mu >= 0``.
With ``W_j = F_j S + G Y_j`` we have ``A_j S + B Y_j = S + T W_j`` and the ``S`` terms cancel::

    -T (W_j + W_j') - T^2 W_j' S^-1 W_j - (S Q S + Y_j' R Y_j) / mu >= 0.

``shift`` hands the solver (25) as printed, where this O(T) quantity is the difference of O(1)
blocks (accuracy is lost as T shrinks).  ``delta`` divides by ``T > 0`` and takes the Schur
complement again::

    [[-(W_j + W_j'), W_j',  S (Q/T)^1/2,  Y_j' (R/T)^1/2],
     [W_j,           S/T,   0,            0             ],
     [(Q/T)^1/2 S,   0,     mu I,         0             ],
     [(R/T)^1/2 Y_j, 0,     0,            mu I          ]]  >= 0.

Both Schur steps are equivalences for ``S > 0``, ``mu > 0``, ``T > 0``: the same feasible set in
``(S, Y_j, mu)``, hence the same optimal mu.  ``delta`` also scales the variables,
``S = D S^ D`` and ``Y_j = E Y^_j D`` with ``D = diag(error_max)`` and
``E = diag(eta_bar, eta_bar / b)`` (a congruence of every LMI), so that every block is O(1):
:meth:`Problem40.assign` sets the scaled data, :meth:`Problem40.solve` returns the unscaled
``S`` and ``Y_j``.

The robust problem (``design.slip_estimate_error = delta > 0``)
-------------------------------------------------------------
The law schedules its gain and inverts the wheel map with an estimate ``i_hat``,
``|i - i_hat| <= delta``; with ``theta = (v_r, v_l, i_hat_r, i_hat_l, eps_r, eps_l)`` the closed
loop is ``e+ = Acl(theta) e + w(theta)``, ``Acl = A(gamma) + B M(eps) K(gamma_hat)``,
``w = B T_w diag(eps) v_ref`` (:mod:`slipbench.design.robust`).  In ``S`` and ``Y_j``, with
``Y(gamma_hat) = sum_j lambda_j(gamma_hat) Y_j`` (the multilinear weights (43) of the estimate),
``Acl S = A(gamma) S + B M(eps) Y(gamma_hat)`` is affine in the variables, and at every vertex
``theta`` of a sound cover of the true set (:func:`slipbench.design.robust.slip_cover`,
:data:`slipbench.design.synthesis.COVER_SPLITS` cells per wheel) the problem asks for

(a) the homogeneous decrease: (25) with ``A_j S + B Y_j`` replaced by ``Acl S`` and the cost
    terms in ``Y(gamma_hat)`` (in the delta form ``W = (Acl S - S) / T``, as above);
(b) the invariance of ``E(P)`` with the constant term, by the S-procedure with a fixed rate
    ``kappa`` in (0, 1): ``(Acl e + w)' P (Acl e + w) - 1 <= kappa (e' P e - 1)`` for every
    ``e`` is the quadratic form in ``(e, 1)`` of
    ``[[kappa P - Acl' P Acl, -Acl' P w], [-w' P Acl, 1 - kappa - w' P w]] >= 0``; its Schur
    complement ``[[kappa P, 0, Acl' P], [0, 1 - kappa, w' P], [P Acl, P w, P]] >= 0`` and the
    congruence with ``diag(S, 1, S)`` give the LMI, linear in ``(S, Y_j)``::

        [[kappa S, 0,         (Acl S)'],
         [0,       1 - kappa, w'      ],
         [Acl S,   w,         S       ]]  >= 0.

    On ``E(P)`` it gives ``V(e+) <= 1``: ``E(P)`` is invariant.  The shift form hands it over
    as printed; the delta form writes ``kappa = 1 - k T`` and ``w = T G c``, takes the Schur
    complement of the last block, divides by ``T`` and takes it back::

        [[-k S - (W + W'), -G c, W'  ],
         [-c' G',          k,    c'G'],
         [W,               G c,  S/T ]]  >= 0,

    where nothing cancels as ``T`` shrinks.  ``1 - kappa`` (``k``) is lowered by
    :data:`INVARIANCE_MARGIN` (``/ T``) so that an answer accurate to the solver's tolerance
    passes the certificate's exact check;
(c) (35), (37), (39) unchanged: the command depends only on ``gamma_hat``, which lies in
    Gamma, and (37), (39) only on ``S``.

Every block is multi-affine in ``theta``, so (a) and (b) at the cover's vertices hold on the
whole cover.  ``kappa`` is not a variable (``kappa S`` would be bilinear):
:func:`slipbench.design.rate_search.search_rate` picks it by a scan and golden-section steps
on ``log(1 - kappa)``.  The LMIs' data depend on the spec through constants, so a robust
problem is compiled again when its spec changes (the rate is a parameter).  The certificate
re-checks the answer on a finer cover and on a dense sample of the true set
(:mod:`slipbench.design.certificate`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from slipbench.design import robust
from slipbench.design.model import LPV_G
from slipbench.design.scheduling import multilinear_weights
from slipbench.design.solvers import SOLVERS
from slipbench.design.spec import DesignSpec, matrix_sqrt
from slipbench.errors import SolverFailed

__all__ = [
    "DEFAULT_KAPPA",
    "FORMULATIONS",
    "GROUPS",
    "INVARIANCE_MARGIN",
    "Problem40",
    "SolveOutcome",
]

GROUPS = ("lyapunov", "input", "state", "performance")
FORMULATIONS = ("delta", "shift")
_N_VERTICES = 16
_N_PSI = 8
#: The invariance LMI (b) asks for ``max_{E(P)} V(e+) <= 1 - INVARIANCE_MARGIN``, so that a
#: solver answer accurate to ~1e-8 passes the certificate's exact check of ``<= 1``.
INVARIANCE_MARGIN = 1e-6
#: The rate a robust problem is assigned before any search.
DEFAULT_KAPPA = 0.9


@dataclass(frozen=True, eq=False)
class _RobustData:
    """The coefficients of the robust LMIs, ``vec_F(LMI_k) = C_k x (+ offset_k)``.

    ``decrease`` (n, 121, nx): (a); ``invariance`` (n, 49, nx), ``offset`` (n, 49): (b) without
    its rate and corner terms, ``rate`` (49, nx) and ``corner`` (7, 7): their coefficients.
    """

    decrease: NDArray
    invariance: NDArray
    offset: NDArray
    rate: NDArray
    corner: NDArray

    def same(self, other: _RobustData) -> bool:
        return all(
            np.array_equal(getattr(self, k), getattr(other, k))
            for k in ("decrease", "invariance", "offset", "rate")
        )


def _robust_data(
    spec: DesignSpec, splits: int, formulation: str, D: NDArray, E: NDArray, n_unique: int
) -> _RobustData:
    """The robust LMIs (a), (b) of ``spec`` at the vertices of its cover with ``splits`` cells per
    wheel, in the (scaled, for ``delta``) variables of :class:`Problem40`.

    Every block is affine in ``x``; evaluated at ``x = 0`` and at the unit vectors, the LMI
    gives its constant and the columns of its coefficient matrix (exact: the map is affine).
    """
    cover = robust.slip_cover(spec.slip_bounds, spec.slip_estimate_error, splits)
    theta = cover.vertices(spec.v_ref_bounds)
    v, hat, eps = theta[:, :2], theta[:, 2:4], theta[:, 4:6]
    lam = _cover_weights(splits)
    check = multilinear_weights(np.concatenate([v, hat], axis=1), spec.gamma_lo, spec.gamma_hi)
    if not np.allclose(check, lam, rtol=0, atol=1e-9):  # pragma: no cover - by construction
        msg = "the cover's estimate weights differ from the ones of its shape"
        raise ValueError(msg)
    if n_unique == 1:  # the unscheduled design: Y(gamma_hat) = Y
        lam = np.ones((len(theta), 1))
    gamma = np.concatenate([v, hat + eps * (1.0 - hat)], axis=1)  # the true slip
    Tw = robust.wheel_transform(spec.wheel_base)
    Mw = np.einsum("ij,nj,jk->nik", Tw, 1.0 - eps, np.linalg.inv(Tw))  # M(eps)
    Gc = (LPV_G @ (Tw @ (eps * v)[..., None]))[..., 0]  # w = T_m G c
    T = spec.sample_time
    if formulation == "shift":
        A, B, w = spec.A(gamma), T * LPV_G @ Mw, T * Gc
        Qh, Rh = matrix_sqrt(spec.Q), matrix_sqrt(spec.R)
    else:
        A = spec.F(gamma) * D[None, None, :] / D[:, None][None]  # D^-1 F D
        B = (LPV_G @ Mw) * E[None, None, :] / D[:, None][None]  # D^-1 G M E
        w = Gc / D[None, :]  # D^-1 G c
        Qh, Rh = matrix_sqrt(spec.Q / T) * D[None, :], matrix_sqrt(spec.R / T) * E[None, :]
    # the unit vectors of x = (vec_F S, vec_F Y_1, ..., mu)
    nx = 9 + 6 * n_unique + 1
    X = np.eye(nx)
    S = X[:, :9].reshape(nx, 3, 3).transpose(0, 2, 1)  # vec_F: S[r, c] at r + 3 c
    Yu = X[:, 9:-1].reshape(nx, n_unique, 3, 2).transpose(0, 1, 3, 2)
    mu = X[:, -1]
    Y = np.einsum("kj,ijab->kiab", lam, Yu)  # Y(gamma_hat) at each vertex, (n, nx, 2, 3)
    W = np.einsum("kab,ibc->kiac", A, S) + np.einsum("kab,kibc->kiac", B, Y)
    Wt = np.swapaxes(W, -1, -2)
    n = len(theta)
    QS = np.broadcast_to(Qh @ S, (n, nx, 3, 3))
    RY = Rh @ Y
    Sb = np.broadcast_to(S, (n, nx, 3, 3))
    I3, I2 = np.eye(3) * mu[:, None, None], np.eye(2) * mu[:, None, None]
    if formulation == "shift":
        top, second, inv_top, inv_last = Sb, Sb, np.zeros_like(W), Sb
    else:
        top, second, inv_top, inv_last = -(W + Wt), Sb / T, -(W + Wt), Sb / T
    La = np.zeros((n, nx, 11, 11))
    La[..., :3, :3], La[..., :3, 3:6] = top, Wt
    La[..., :3, 6:9], La[..., :3, 9:] = np.swapaxes(QS, -1, -2), np.swapaxes(RY, -1, -2)
    La[..., 3:6, :3], La[..., 3:6, 3:6] = W, second
    La[..., 6:9, :3], La[..., 6:9, 6:9] = QS, np.broadcast_to(I3, (n, nx, 3, 3))
    La[..., 9:, :3], La[..., 9:, 9:] = RY, np.broadcast_to(I2, (n, nx, 2, 2))
    Lb = np.zeros((n, nx, 7, 7))
    Lb[..., :3, :3], Lb[..., :3, 4:], Lb[..., 4:, :3], Lb[..., 4:, 4:] = inv_top, Wt, W, inv_last
    off = np.zeros((n, 7, 7))
    off[:, 4:, 3], off[:, 3, 4:] = w, w
    if formulation != "shift":
        off[:, :3, 3], off[:, 3, :3] = -w, -w
    rate = np.zeros((nx, 7, 7))
    rate[:, :3, :3] = S if formulation == "shift" else -S
    corner = np.zeros((7, 7))
    corner[3, 3] = 1.0

    def vec(L: NDArray) -> NDArray:  # (..., nx, m, m) -> (..., m*m, nx), vec_F rows
        m = L.shape[-1]
        return np.moveaxis(np.swapaxes(L, -1, -2).reshape(*L.shape[:-2], m * m), -2, -1)

    return _RobustData(
        decrease=vec(La),
        invariance=vec(Lb),
        offset=np.swapaxes(off, -1, -2).reshape(n, 49),
        rate=vec(rate),
        corner=corner,
    )


def _cover_weights(splits: int) -> NDArray:
    """The multilinear weights (43) of ``gamma_hat`` at the vertices of a cover with ``splits``
    cells per wheel, (64 splits^2, 16): the estimate corners sit at fixed fractions of Gamma
    (``v_ref`` at its bounds, ``i_hat`` at ``k / splits``), whatever the design's numbers."""
    theta = robust.slip_cover((0.0, 0.5), 0.0, splits).vertices((0.0, 1.0))
    unit = np.concatenate([theta[:, :2], 2.0 * theta[:, 2:4]], axis=1)
    lam = multilinear_weights(np.round(unit * splits) / splits, np.zeros(4), np.ones(4))
    lam[np.abs(lam) < 1e-12] = 0.0
    return lam


def _sym(M: cp.Expression) -> cp.Expression:
    return 0.5 * (M + M.T)


@dataclass(frozen=True, eq=False)
class SolveOutcome:
    """What one solve of problem (40) returned, before any status policy.

    Attributes
    ----------
    status : str
        cvxpy's status (``optimal``, ``infeasible``, ``optimal_inaccurate``, ...).
    mu : float or None
        The solver's objective (None when it gave none).
    S : (3, 3) array or None
        The solver's ``S``.
    Y : (16, 2, 3) array or None
        The solver's ``Y_j``.
    compile_s, solve_s : float
        cvxpy compile time (0 when the compiled problem was re-used) and the solver's time [s].
    """

    status: str
    mu: float | None
    S: NDArray | None
    Y: NDArray | None
    compile_s: float
    solve_s: float


class Problem40:
    """Problem (40) as a parametrised cvxpy problem.

    Parameters
    ----------
    groups : iterable of str
        Constraint groups to include (default: all of :data:`GROUPS`); the infeasibility
        diagnosis builds instances without one group.
    formulation : {"delta", "shift"}
        ``shift``: (25) as printed, in ``A_j S + B Y_j``.  ``delta`` (default): the same
        inequality divided by ``T_m`` and written in ``W_j = F_j S + G Y_j`` (see the module
        docstring), with the decision variables scaled; same feasible set, same mu.
    fixed : bool
        One gain for every vertex (``Y_j = Y``): the unscheduled design ``lmi_fixed``, whose
        mu is never below the scheduled one (the scheduled problem can always take Y_j = Y).
    cover_splits : int, optional
        The robust problem (for ``design.slip_estimate_error > 0``, see the module
        docstring): the group ``lyapunov``
        becomes the homogeneous decrease and the invariance of ``E(P)`` at the vertices of
        :func:`slipbench.design.robust.slip_cover` with this many cells per wheel
        (``64 cover_splits**2`` vertices).  None (default): the nominal problem.
    """

    def __init__(
        self,
        groups: Iterable[str] = GROUPS,
        formulation: str = "delta",
        *,
        fixed: bool = False,
        cover_splits: int | None = None,
    ) -> None:
        if formulation not in FORMULATIONS:
            msg = f"formulation must be one of {', '.join(FORMULATIONS)}, found {formulation!r}"
            raise ValueError(msg)
        if cover_splits is not None and not (isinstance(cover_splits, int) and cover_splits >= 1):
            msg = f"cover_splits must be an integer >= 1 or None, found {cover_splits!r}"
            raise ValueError(msg)
        self.cover_splits = cover_splits
        self.groups = tuple(g for g in GROUPS if g in set(groups))
        self.formulation = formulation
        n, m = 3, 2
        self.S = cp.Variable((n, n), symmetric=True, name="S")
        self.mu = cp.Variable(name="mu")
        self.fixed = bool(fixed)
        if self.fixed:
            self.Y = [cp.Variable((m, n), name="Y")] * _N_VERTICES
        else:
            self.Y = [cp.Variable((m, n), name=f"Y{j}") for j in range(_N_VERTICES)]
        # shift: A_j and B; delta: the scaled F_j and G (see assign)
        self.A = [cp.Parameter((n, n), name=f"A{j}") for j in range(_N_VERTICES)]
        self.C = [cp.Parameter((m, m), name=f"C{j}") for j in range(_N_VERTICES)]
        self.B = cp.Parameter((n, m), name="B")
        self.Qh = cp.Parameter((n, n), name="Qh")
        self.Rh = cp.Parameter((m, m), name="Rh")
        self.inv_T = cp.Parameter(nonneg=True, name="inv_T")
        self.eta2 = cp.Parameter(nonneg=True, name="eta_bar_sq")
        self.emax2 = cp.Parameter(n, nonneg=True, name="emax_sq")
        self.psi = cp.Parameter((_N_PSI, n), name="psi")
        self._scale: tuple[NDArray, NDArray] = (np.ones(n), np.ones(m))

        S, mu = self.S, self.mu
        z = np.zeros
        cons: list[cp.Constraint] = [S >> 0]
        for A, C, Y in zip(self.A, self.C, self.Y, strict=True):
            if "lyapunov" in self.groups and cover_splits is None:  # (25)
                AY = A @ S + self.B @ Y  # shift: A S + B Y; delta: W = F S + G Y (scaled)
                QS = self.Qh @ S
                RY = self.Rh @ Y
                if formulation == "shift":
                    top, second = S, S
                else:
                    top, second = -(AY + AY.T), self.inv_T * S
                M = cp.bmat(
                    [
                        [top, AY.T, QS.T, RY.T],
                        [AY, second, z((n, n)), z((n, m))],
                        [QS, z((n, n)), mu * np.eye(n), z((n, m))],
                        [RY, z((m, n)), z((m, n)), mu * np.eye(m)],
                    ]
                )
                cons.append(_sym(M) >> 0)
            if "input" in self.groups:  # (35), one per wheel
                for w in range(m):
                    CY = C[w : w + 1, :] @ Y
                    N = cp.bmat([[cp.reshape(self.eta2, (1, 1), order="C"), CY], [CY.T, S]])
                    cons.append(_sym(N) >> 0)
        if "state" in self.groups:  # (37)
            cons.append(cp.diag(S) <= self.emax2)
        if "performance" in self.groups:  # (39)
            for k in range(_N_PSI):
                p = cp.reshape(self.psi[k, :], (1, n), order="C")
                N = cp.bmat([[np.ones((1, 1)), p], [p.T, S]])
                cons.append(_sym(N) >> 0)
        self.problem = cp.Problem(cp.Minimize(mu), cons)
        self._compiled_for: set[str] = set()
        # the robust problem: (a) and (b) are added by assign(), for the spec's cover
        self._base = cons
        self._robust: _RobustData | None = None
        self._robust_spec: DesignSpec | None = None
        self._Y_unique = self.Y[:1] if self.fixed else self.Y
        self._n_unique = len(self._Y_unique)
        self.rate = cp.Parameter(nonneg=True, name="rate")
        self.corner = cp.Parameter(nonneg=True, name="corner")
        self.kappa = float("nan")

    @property
    def robust(self) -> bool:
        """Built for a slip-estimate error (``cover_splits`` given)."""
        return self.cover_splits is not None

    def _robust_constraints(self, data: _RobustData) -> list[cp.Constraint]:
        """(a) and (b) at every cover vertex, each LMI one affine map of the variables.

        The LMIs are affine in ``x = (vec S, vec Y_1, ..., vec Y_16, mu)``; their coefficients
        (:func:`_robust_data`) are read off in numpy, so cvxpy compiles one matrix product per
        LMI instead of a block matrix of products (~20x faster on 64 vertices and more).
        """
        x = cp.Variable(data.decrease.shape[2], name="x")  # one leaf: cvxpy walks less
        cons: list[cp.Constraint] = [
            x
            == cp.hstack(
                [
                    cp.vec(self.S, order="F"),
                    *(cp.vec(Y, order="F") for Y in self._Y_unique),
                    self.mu,
                ]
            )
        ]
        size_a, size_b = math.isqrt(data.decrease.shape[1]), math.isqrt(data.invariance.shape[1])
        rate = self.rate * (sparse.csr_array(data.rate) @ x)
        for k in range(len(data.decrease)):
            Ma = cp.reshape(sparse.csr_array(data.decrease[k]) @ x, (size_a, size_a), order="F")
            cons.append(_sym(Ma) >> 0)
            Mb = (
                cp.reshape(
                    sparse.csr_array(data.invariance[k]) @ x + data.offset[k] + rate,
                    (size_b, size_b),
                    order="F",
                )
                + self.corner * data.corner
            )
            cons.append(_sym(Mb) >> 0)
        return cons

    def set_rate(self, kappa: float, spec: DesignSpec) -> None:
        """The S-procedure rate ``kappa`` in (0, 1) of the invariance LMI (b) (robust only)."""
        if not self.robust:
            return
        if not 0.0 < kappa < 1.0 - INVARIANCE_MARGIN:
            msg = f"kappa must lie in (0, {1 - INVARIANCE_MARGIN:g}), found {kappa!r}"
            raise ValueError(msg)
        T = 1.0 if self.formulation == "shift" else spec.sample_time
        # delta: rate k = (1 - kappa) / T and corner k - margin / T; shift: kappa, 1 - kappa - m
        self.rate.value = kappa if self.formulation == "shift" else (1.0 - kappa) / T
        self.corner.value = (1.0 - kappa - INVARIANCE_MARGIN) / T
        self.kappa = float(kappa)

    def _assign_robust(self, spec: DesignSpec, D: NDArray, E: NDArray) -> None:
        """Build the robust constraints for ``spec`` (their data are constants: the problem is
        recompiled when the spec's cover data change; the rate is a parameter)."""
        if "lyapunov" not in self.groups or spec is self._robust_spec:
            return  # the same spec again (the rate search): its data are in place
        self._robust_spec = spec
        data = _robust_data(spec, self.cover_splits, self.formulation, D, E, self._n_unique)
        if self._robust is None or not data.same(self._robust):
            self._robust = data
            self.problem = cp.Problem(
                cp.Minimize(self.mu), [*self._base, *self._robust_constraints(data)]
            )
            self._compiled_for = set()
        if self.rate.value is None:
            self.set_rate(DEFAULT_KAPPA, spec)

    def assign(self, spec: DesignSpec) -> None:
        """Set every parameter from ``spec`` (no recompilation on the next solve)."""
        if self.robust != spec.robust:
            msg = (
                f"problem built {'with' if self.robust else 'without'} a slip cover, spec has "
                f"slip_estimate_error {spec.slip_estimate_error:g}"
            )
            raise ValueError(msg)
        C, _ = spec.input_map(spec.vertices)
        T = spec.sample_time
        self.inv_T.value = 1.0 / T
        if self.formulation == "shift":
            A = spec.A(spec.vertices)
            for j in range(_N_VERTICES):
                self.A[j].value = A[j]
                self.C[j].value = C[j]
            self.B.value = spec.B
            self.Qh.value = matrix_sqrt(spec.Q)
            self.Rh.value = matrix_sqrt(spec.R)
            self.eta2.value = spec.input_margin**2
            self.emax2.value = np.asarray(spec.error_max) ** 2
            self.psi.value = spec.performance_vertices
            self._scale = (np.ones(3), np.ones(2))
            if self.robust:
                self._assign_robust(spec, np.ones(3), np.ones(2))
            return
        # delta: S = D S^ D, Y_j = E Y^_j D with D = diag(error_max), E = diag(eta, eta / b),
        # so that every decision variable and every block is O(1) whatever the robot and T_m.
        eta = spec.eta_bar
        D = np.asarray(spec.error_max, dtype=float)
        E = np.array([eta, eta / spec.wheel_base])
        F = spec.F(spec.vertices)
        for j in range(_N_VERTICES):
            self.A[j].value = F[j] * D[None, :] / D[:, None]  # D^-1 F_j D
            self.C[j].value = C[j] * E[None, :] / eta  # C_j E / eta_bar
        self.B.value = LPV_G * E[None, :] / D[:, None]  # D^-1 G E
        self.Qh.value = matrix_sqrt(spec.Q / T) * D[None, :]  # (Q/T)^(1/2) D
        self.Rh.value = matrix_sqrt(spec.R / T) * E[None, :]  # (R/T)^(1/2) E
        self.eta2.value = (spec.input_margin / eta) ** 2  # 1 unless the lower bound is tighter
        self.emax2.value = np.ones(3)
        self.psi.value = spec.performance_vertices / D[None, :]
        self._scale = (D, E)
        if self.robust:
            self._assign_robust(spec, D, E)

    def solve(
        self, spec: DesignSpec, solver: str = "clarabel", *, kappa: float | None = None, **options
    ) -> SolveOutcome:
        """Assign ``spec`` and solve; return status, values and timings (no status policy).

        ``kappa``: the S-procedure rate of the robust problem (default: the last one set, or
        :data:`DEFAULT_KAPPA`); ignored by the nominal problem.

        Raises
        ------
        SolverFailed
            When the solver raises.
        """
        self.assign(spec)
        if kappa is not None:
            self.set_rate(kappa, spec)
        name = SOLVERS.get(solver)
        if name is None:
            msg = f"unknown solver {solver!r}; expected one of {sorted(SOLVERS)}"
            raise SolverFailed(msg)
        first = solver not in self._compiled_for
        try:
            with warnings.catch_warnings():
                # cvxpy warns on inaccurate solutions; synthesize()'s status policy decides.
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                self.problem.solve(solver=name, **options)
        except Exception as exc:  # any solver crash (SolverError, bad option, ...) -> one line
            detail = str(exc).splitlines()[0] if str(exc) else ""
            msg = f"solver {solver} failed on problem (40): {type(exc).__name__}: {detail}"
            raise SolverFailed(msg) from exc
        self._compiled_for.add(solver)
        stats = self.problem.solver_stats
        D, E = self._scale
        S = None if self.S.value is None else np.array(self.S.value) * D[:, None] * D[None, :]
        Y = None
        if self.Y[0].value is not None:
            Y = np.array([y.value for y in self.Y]) * E[None, :, None] * D[None, None, :]
        return SolveOutcome(
            status=str(self.problem.status),
            mu=None if self.mu.value is None else float(self.mu.value),
            S=S,
            Y=Y,
            compile_s=float(self.problem.compilation_time or 0.0) if first else 0.0,
            solve_s=float(stats.solve_time or 0.0) if stats is not None else 0.0,
        )
