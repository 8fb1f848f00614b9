"""Problem (40): the LMI synthesis of the vertex gains, with an explicit solver-status policy.

:class:`Problem40` builds the cvxpy problem once, with the design data as
:class:`cvxpy.Parameter` objects (DPP), so a sweep re-solves it without recompiling.
:func:`synthesize` assigns a :class:`~.spec.DesignSpec`, solves, refuses anything but
an ``optimal`` status, and certifies the answer with :func:`slipbench.design.certificate.certify`.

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
:data:`COVER_SPLITS` cells per wheel) the problem asks for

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
whole cover.  ``kappa`` is not a variable (``kappa S`` would be bilinear): :func:`search_rate`
picks it by a scan and golden-section steps on ``log(1 - kappa)``.  The LMIs' data depend on the
spec through constants, so a robust problem is compiled again when its spec changes (the rate
is a parameter).  The certificate re-checks the answer on a finer cover and on a dense sample
of the true set (:mod:`slipbench.design.certificate`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from slipbench.design import robust
from slipbench.design.certificate import Certificate, certify
from slipbench.design.model import LPV_G
from slipbench.design.scheduling import multilinear_weights
from slipbench.design.spec import DesignSpec, matrix_sqrt
from slipbench.errors import DesignInfeasible, SolverFailed

__all__ = [
    "FORMULATIONS",
    "GROUPS",
    "LADDERS",
    "Attempt",
    "Problem40",
    "SolveOutcome",
    "SynthesisResult",
    "ladder",
    "synthesize",
]

GROUPS = ("lyapunov", "input", "state", "performance")
FORMULATIONS = ("delta", "shift")
_SOLVERS = {"clarabel": cp.CLARABEL, "cvxopt": cp.CVXOPT, "scs": cp.SCS}
_N_VERTICES = 16

_TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
_EQUILIBRATE = {"equilibrate_max_iter": 50}
_REFINE = {
    "iterative_refinement_reltol": 1e-14,
    "iterative_refinement_abstol": 1e-14,
    "iterative_refinement_max_iter": 50,
}


@dataclass(frozen=True)
class Attempt:
    """One rung of the settings ladder: a form of problem (40), a solver and its settings.

    Attributes
    ----------
    formulation : {"delta", "shift"} or None
        The form to solve; None: the spec's own (``design.formulation``).  A rung with a form
        of its own is an alternative for specs in another form, skipped when the spec already
        asks for it.
    solver : str
        The conic solver (a key of the solver table).
    options : dict
        Its settings.
    label : str
        Why this rung is on the ladder (documentation; the recorded attempt is the form, the
        solver and the settings, see :meth:`describe`).
    after_crash : bool
        Tried next, before the rungs in between, when a rung in another form crashed.
    """

    formulation: str | None
    solver: str
    options: dict = field(default_factory=dict)
    label: str = ""
    after_crash: bool = False

    def describe(self) -> str:
        """``<form> form, <solver> <settings>`` as recorded in ``attempts``."""
        settings = ", ".join(
            f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in self.options.items()
        )
        return f"{self.formulation} form, {self.solver} {settings or 'defaults'}"


def _shift_fallback(solver: str) -> Attempt:
    return Attempt(
        "shift",
        solver,
        {},
        "last resort of a delta design that gave neither a proof nor a certified answer: the "
        "same feasible set, in which Clarabel finds infeasibility certificates where the delta "
        "form ends in a numerical error (mu grows without bound there); asked first when the "
        "delta form crashes",
        after_crash=True,
    )


#: CVXOPT's KKT solver (:data:`_CVXOPT_QR` first): on problem (40) its default Cholesky KKT
#: solver stops on a singular KKT matrix a few iterations from the optimum (measured: the paper
#: config, the b = 0.43 m robot of issue 19), the QR one does not and certifies them and the small
#: robot where every Clarabel rung crashes; cvxpy's LDL ("robust") is the slowest (~3x).
_CVXOPT_QR = {"kktsolver": "qr"}
_CVXOPT_ROBUST = {"kktsolver": "robust"}

_CLARABEL_RUNGS = (
    Attempt(None, "clarabel", _TIGHT, "tight tolerances"),
    Attempt(None, "clarabel", {**_TIGHT, **_EQUILIBRATE}, "tight, longer equilibration"),
    Attempt(None, "clarabel", {**_TIGHT, **_REFINE}, "tight, finer iterative refinement"),
    Attempt(None, "clarabel", _REFINE, "finer iterative refinement"),
    Attempt(None, "clarabel", _EQUILIBRATE, "longer equilibration"),
    Attempt(None, "clarabel", {}, "Clarabel's defaults"),
    _shift_fallback("clarabel"),
)
_CVXOPT_RUNGS = (
    Attempt(None, "cvxopt", _CVXOPT_QR, "CVXOPT with its QR-based KKT solver"),
    Attempt(None, "cvxopt", {}, "CVXOPT's defaults (Cholesky KKT solver)"),
    Attempt(None, "cvxopt", _CVXOPT_ROBUST, "CVXOPT with cvxpy's LDL KKT solver (slowest)"),
)

#: The attempts tried in turn, per configured solver, until a solve gives a proof of
#: infeasibility or an answer that certifies (``design.solver_options`` are merged into every
#: rung, the user's keys winning: :func:`ladder`).  Clarabel: tight tolerances first (the delta
#: form is conditioned well enough to reach them, and mu is then accurate to ~1e-8); then longer
#: equilibration and tighter iterative refinement, which on the robot configs of
#: ``configs/robots/`` turn Clarabel's ``optimal_inaccurate`` into ``optimal`` (measured: no one
#: setting certifies all of them and the paper config at T_m = 0.002 .. 0.1 s; this ladder does);
#: then Clarabel's defaults; then the shift form.  When all of these crash, are inaccurate or
#: fail the certificate, the other interior-point solver: CVXOPT, QR then LDL KKT solver (its
#: Cholesky default is left out: it stops on a singular KKT matrix where QR does not; ~4 s a
#: solve against Clarabel's ~0.2 s, hence last).  ``cvxopt``: its own three rungs first, then
#: Clarabel's ladder.  ``scs`` (first order, inaccurate on (40)) keeps its own two rungs.
#: The certificate alone decides which answer is returned.
LADDERS: dict[str, tuple[Attempt, ...]] = {
    "clarabel": (*_CLARABEL_RUNGS, _CVXOPT_RUNGS[0], _CVXOPT_RUNGS[2]),
    "cvxopt": (*_CVXOPT_RUNGS, *_CLARABEL_RUNGS),
    "scs": (
        Attempt(None, "scs", {}, "SCS's defaults"),
        _shift_fallback("scs"),
    ),
}


def ladder(spec: DesignSpec, solver: str, solver_options: dict | None = None) -> list[Attempt]:
    """The attempts :func:`synthesize` makes for ``spec``, in order, each in a definite form.

    ``solver_options`` (``design.solver_options``, settings of ``solver``) are merged into every
    rung of the ladder, the user's keys winning over the rung's: ``{verbose: true}`` or a
    larger ``max_iter`` leaves the ladder, and what it certifies, as it is.  A rung of another
    solver (Clarabel's CVXOPT tail, CVXOPT's Clarabel rungs) takes those of the settings it has
    under the same name and type (``verbose``); a rung the merge makes the same as an earlier
    one is not tried twice.

    Raises
    ------
    SolverFailed
        For a solver without a ladder.
    """
    form = spec.formulation
    rungs = LADDERS.get(solver)
    if rungs is None:
        msg = f"unknown solver {solver!r}; expected one of {sorted(LADDERS)}"
        raise SolverFailed(msg)
    given = dict(solver_options or {})
    out: list[Attempt] = []
    for a in rungs:
        if a.formulation == form:
            continue  # an alternative for specs in another form
        options = {**a.options, **_carried(given, solver, a.solver)}
        attempt = dataclasses.replace(a, formulation=a.formulation or form, options=options)
        if all(_key(attempt) != _key(b) for b in out):
            out.append(attempt)
    return out


def _key(a: Attempt) -> tuple:
    return a.formulation, a.solver, tuple(sorted(a.options.items()))


def _carried(options: dict, solver: str, to: str) -> dict:
    """The settings of ``solver`` in ``options`` that a rung of solver ``to`` takes: all of them
    for the same solver, else those ``to`` has under the same name and type."""
    if not options or to == solver:
        return options
    from slipbench.design.solvers import check_options

    out = {}
    for key, value in options.items():
        try:
            out |= check_options(to, {key: value})
        except ValueError:
            continue
    return out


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
class SynthesisResult:
    """A solved and certified instance of problem (40).

    Attributes
    ----------
    spec : DesignSpec
        The design that was solved.
    mu : float
        Optimal cost bound of (40) (V(e) = mu e'Pe <= mu on Psi).
    S, P : (3, 3) arrays
        ``S = P^-1`` from the solver and ``P``; the invariant ellipsoid is ``e'Pe <= 1``.
    gains : (16, 2, 3) array
        Vertex gains ``K_j = Y_j S^-1``, ``u = K e``.
    Y : (16, 2, 3) array
        The solver's ``Y_j``.
    vertices : (16, 4) array
        Gamma vertices, columns v_r_ref, v_l_ref, i_r, i_l.
    solver, status : str
        Solver name and cvxpy status (always ``optimal`` for a returned result).
    solver_options : dict
        The settings of the solve that gave this result.
    attempts : tuple of str
        Every solve tried, with its settings and status (see :data:`LADDERS`).
    compile_s, solve_s, certificate_s, total_s : float
        cvxpy compile time (0 when the compiled problem was reused), the solver's own solve
        time, the certificate's time, and wall time of :func:`synthesize` [s].
    certificate : Certificate
        The independent a-posteriori check.
    robust : RobustSynthesis or None
        For ``slip_estimate_error > 0``: the synthesis cover and the rate (None otherwise).
    """

    spec: DesignSpec
    mu: float
    S: NDArray
    P: NDArray
    gains: NDArray
    Y: NDArray
    vertices: NDArray
    solver: str
    status: str
    solver_options: dict
    attempts: tuple[str, ...]
    compile_s: float
    solve_s: float
    certificate_s: float
    total_s: float
    certificate: Certificate = field(repr=False)
    robust: robust.RobustSynthesis | None = None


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
        (:func:`_robust_lmis`) are read off in numpy, so cvxpy compiles one matrix product per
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
        name = _SOLVERS.get(solver)
        if name is None:
            msg = f"unknown solver {solver!r}; expected one of {sorted(_SOLVERS)}"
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


#: Without (39) the problem is homogeneous (S = 0, Y = 0, mu = 0 is always feasible), so
#: "removing" the performance group means shrinking Psi by this factor instead (a factor of
#: 1e-2 or less makes Clarabel return optimal_inaccurate on the paper's data).
PSI_SHRINK = 0.1


def _diagnose(spec: DesignSpec, solver: str, options: dict, formulation: str) -> tuple[str, ...]:
    """Constraint groups whose removal makes (40) feasible (single groups first, then pairs).

    The performance group is relaxed, not removed: Psi shrunk by :data:`PSI_SHRINK` asks for
    *some* non-trivial invariant ellipsoid.
    """
    optional = [g for g in GROUPS if g != "lyapunov"]
    relaxed = dataclasses.replace(spec, performance_box=spec.performance_box * PSI_SHRINK)
    for size in (1, 2):
        culprits = []
        for drop in itertools.combinations(optional, size):
            keep = [g for g in GROUPS if g not in drop or g == "performance"]
            target = relaxed if "performance" in drop else spec
            try:
                raw = Problem40(keep, formulation).solve(target, solver, **options)
            except SolverFailed:
                continue
            if raw.status == cp.OPTIMAL:
                culprits.append("+".join(drop))
        if culprits:
            return tuple(culprits)
    return ()


_GROUP_FIX = {
    "input": "without the input constraints (35)",
    "state": "without the state constraints (37)",
    "performance": f"with the performance region Psi (39) shrunk {1 / PSI_SHRINK:g}x",
}


def synthesize(
    spec: DesignSpec,
    solver: str = "clarabel",
    *,
    problem: Problem40 | None = None,
    solver_options: dict | None = None,
    diagnose: bool = True,
    fixed: bool = False,
) -> SynthesisResult:
    """Solve problem (40) for ``spec`` and certify the answer.

    The attempts of :func:`ladder` are made in turn: a proof of infeasibility ends the search, an
    answer that is not ``optimal`` or fails the certificate moves on to the next attempt, and
    the first certified answer is returned; every attempt is recorded in ``attempts`` (and in
    the ``tried`` of the error when none succeeds).

    Parameters
    ----------
    spec : DesignSpec
        A checked design (``DesignSpec.from_config`` refuses meaningless ones).
    solver : {"clarabel", "cvxopt", "scs"}
        Conic solver asked first (its ladder, :data:`LADDERS`).
    problem : Problem40, optional
        A problem to re-use (a sweep builds one and re-solves it); a new one by default.
    solver_options : dict, optional
        Settings of ``solver`` merged into every rung of its ladder, the given keys winning
        (e.g. ``{"max_iters": 10}`` for SCS; see :func:`ladder`).
    diagnose : bool
        On infeasibility, re-solve without each constraint group to name the culprit.
    fixed : bool
        Solve the unscheduled problem (one gain for all vertices, see :class:`Problem40`).

    Returns
    -------
    SynthesisResult
        The first certified answer; when none certified, the last attempt's optimal answer
        (``result.certificate.passed`` is then False): the caller decides; the CLI refuses to
        write such a design.

    Raises
    ------
    DesignInfeasible
        The solver proved (40) infeasible (status ``infeasible``); ``groups`` names what makes
        it so.
    SolverFailed
        The solver raised, or its status is neither ``optimal`` nor ``infeasible``
        (``optimal_inaccurate`` and ``infeasible_inaccurate`` included).
    """
    t0 = time.perf_counter()
    if spec.robust:
        return _synthesize_robust(spec, solver, problem, solver_options, fixed, t0)
    problem = (
        problem if problem is not None else Problem40(formulation=spec.formulation, fixed=fixed)
    )
    _check_problem(problem, spec, fixed)
    problems = {problem.formulation: problem}  # another form is built only if it is reached

    def build(form: str) -> Problem40:
        return Problem40(formulation=form, fixed=fixed)

    return _run_ladder(spec, ladder(spec, solver, solver_options), problems, build, t0, diagnose)


def _check_problem(problem: Problem40, spec: DesignSpec, fixed: bool) -> None:
    if problem.fixed != fixed:
        msg = f"problem built with fixed={problem.fixed}, asked for fixed={fixed}"
        raise ValueError(msg)
    if problem.formulation != spec.formulation:
        msg = f"problem built for {problem.formulation!r}, spec asks for {spec.formulation!r}"
        raise ValueError(msg)


def _run_ladder(
    spec: DesignSpec,
    pending: list[Attempt],
    problems: dict,
    build,
    t0: float,
    diagnose: bool,
    *,
    kappa: float | None = None,
    tried: list[str] | None = None,
    compile_s: float = 0.0,
    first: SolveOutcome | None = None,
) -> SynthesisResult:
    """The attempts ``pending`` in turn (see :func:`synthesize`); ``problems`` by form, others
    made by ``build(form)``; ``kappa`` the rate of a robust problem; ``first`` the outcome of
    the first attempt when it was solved already (by the rate search)."""
    tried = [] if tried is None else tried
    rate = {} if kappa is None else {"kappa": kappa}
    while pending:
        attempt = pending.pop(0)
        last = not pending
        form = attempt.formulation
        if form not in problems:
            problems[form] = build(form)
        try:
            raw = first or problems[form].solve(spec, attempt.solver, **rate, **attempt.options)
            first = None
        except SolverFailed as exc:  # a crash under these settings: try the next ones
            tried.append(f"{attempt.describe()}: crashed")
            if last:
                msg = f"{exc} (tried {'; '.join(tried)})"
                raise SolverFailed(msg, None, tuple(tried)) from exc
            pending = _after_crash(pending, form)
            continue
        tried.append(f"{attempt.describe()}: {raw.status}")
        compile_s += raw.compile_s
        if raw.status == cp.INFEASIBLE:  # a proof, whatever the settings and the form
            if kappa is not None:  # of this rate only
                raise _robust_infeasible(spec, tried)
            raise _infeasible(spec, attempt, diagnose)
        if raw.status != cp.OPTIMAL:
            if last:
                raise _not_optimal(attempt, raw, tried)
            continue
        result = _certified(spec, raw, attempt, tuple(tried), t0, compile_s)
        if result.certificate.passed or last:
            return result
        tried[-1] += " but fails the certificate"
    msg = "no settings to try"  # pragma: no cover - a ladder is never empty
    raise SolverFailed(msg)


#: Cells per wheel of the synthesis covers (64, 256 and 1024 vertices): the next is tried
#: only when the answer on one fails the certificate (the covers are nested, so an answer
#: on a coarser cover holds on a finer one; the finer is less conservative and may land where
#: round-off passes), with the rate search restricted to the golden-section steps around the
#: coarser cover's rate.  A design infeasible on the first cover is not tried on finer ones
#: (measured on the paper config: a solve takes ~1.5 s on 1 cell, ~8 s on 2, ~35 s on 4).
#: The unscheduled design (``fixed``) uses the first cover only.
COVER_SPLITS = (1, 2, 4)
#: The rate search (:func:`search_rate`): ``r = 1 - kappa`` scanned down from ``T_m`` times
#: :data:`RATE_START` [1/s] (at most :data:`RATE_MAX`) by the factor :data:`RATE_STEP` to
#: ``T_m`` times :data:`RATE_FLOOR` [1/s], then :data:`GOLDEN_STEPS` golden-section solves on
#: ``log r``.
RATE_START, RATE_MAX, RATE_STEP, RATE_FLOOR, GOLDEN_STEPS = 1.0, 0.5, 10**0.5, 1e-4, 4


@dataclass(frozen=True)
class RateSearch:
    """Outcome of :func:`search_rate`: the best ``kappa`` found and its ``mu`` (inf: none
    feasible), every ``(kappa, mu)`` solved, in order (mu inf when not optimal), the compile
    time, and the solve at the best ``kappa`` (re-used as the ladder's first attempt)."""

    kappa: float
    mu: float
    solves: tuple[tuple[float, float], ...]
    compile_s: float = 0.0
    outcome: SolveOutcome | None = field(default=None, repr=False)


def search_rate(
    problem: Problem40,
    spec: DesignSpec,
    attempt: Attempt,
    around: float | None = None,
    *,
    refine: bool = True,
) -> RateSearch:
    """The S-procedure rate ``kappa`` of the invariance LMI (b) with the smallest ``mu``.

    ``mu(kappa)`` is finite on an interval below one: a ``kappa`` too small asks for more
    contraction than the gains can give, one too close to one leaves no room for the constant
    term (``w' P w <= 1 - kappa`` at ``e = 0``).  With ``r = 1 - kappa`` on a log scale:
    scan down from ``r = T_m * RATE_START`` (a decay rate of 1/s; at most 0.5) by half decades
    to the interval's lower end (the first infeasible ``r`` after a feasible one) or to
    ``T_m * RATE_FLOOR``, or up to 0.5 when nothing below is feasible; when nothing is, the
    same scan on the points half way between (the interval narrows to a point as delta grows
    to the largest that is feasible); then golden-section steps on ``log r`` between the
    neighbours of the best point (an infeasible or failed solve counts as ``mu = inf``).  Each
    solve is one of ``attempt`` (the ladder's first rung); ~9 on the paper config at 0.01,
    ~20 to conclude that none is feasible.
    ``around``: skip the scan and take this ``kappa`` as the best point (a finer cover starts
    from the coarser cover's rate); ``refine=False``: the scan only (enough to tell whether
    some rate is feasible).
    """
    cache: dict[float, float] = {}
    outcomes: dict[float, SolveOutcome] = {}
    compile_s = 0.0

    def mu_at(log_r: float) -> float:
        nonlocal compile_s
        if log_r not in cache:
            try:
                raw = problem.solve(
                    spec, attempt.solver, kappa=1.0 - 10.0**log_r, **attempt.options
                )
                compile_s += raw.compile_s
                ok = raw.status == cp.OPTIMAL and raw.mu is not None
                cache[log_r] = float(raw.mu) if ok else float("inf")
                outcomes[log_r] = raw
            except (SolverFailed, ValueError):
                cache[log_r] = float("inf")
        return cache[log_r]

    step = math.log10(RATE_STEP)
    top = math.log10(RATE_MAX)
    start = min(math.log10(spec.sample_time * RATE_START), top)
    floor = math.log10(spec.sample_time * RATE_FLOOR)
    grid: list[float] = [] if around is None else [math.log10(1.0 - around)]

    def feasible() -> bool:
        return any(map(math.isfinite, cache.values()))

    def scan(offset: float) -> None:  # down from start to the window's lower end, else up
        x = start - offset
        while x >= floor - 1e-12:
            was = feasible()
            grid.append(x)
            if not math.isfinite(mu_at(x)) and was:
                return
            x -= step
        x = start - offset + step
        while x <= top + 1e-12 and not feasible():
            grid.append(x)
            mu_at(x)
            x += step

    if around is None:
        scan(0.0)
        if not feasible():  # a narrow window between the points (near the largest delta)
            scan(0.5 * step)
    best = min(grid, key=mu_at)
    if refine and math.isfinite(mu_at(best)):
        lo, hi = best - step, best + step  # golden section on [lo, hi] (log10 r)
        g = (math.sqrt(5.0) - 1.0) / 2.0
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        for _ in range(GOLDEN_STEPS - 1):
            if mu_at(a) <= mu_at(b):
                hi, b = b, a
                a = hi - g * (hi - lo)
            else:
                lo, a = a, b
                b = lo + g * (hi - lo)
        best = min(cache, key=lambda k: cache[k])
    solves = tuple((1.0 - 10.0**k, v) for k, v in cache.items())
    return RateSearch(1.0 - 10.0**best, cache[best], solves, compile_s, outcomes.get(best))


def _synthesize_robust(
    spec: DesignSpec,
    solver: str,
    problem: Problem40 | None,
    solver_options: dict | None,
    fixed: bool,
    t0: float,
) -> SynthesisResult:
    """The robust problem (40): rate search, then the ladder at the best rate, on the covers of
    :data:`COVER_SPLITS` in turn until the certificate passes."""
    tried: list[str] = []
    result = None
    kappa = None
    # the unscheduled design is a baseline to compare with: its coarsest cover only
    for splits in COVER_SPLITS[:1] if fixed else COVER_SPLITS:
        reuse = (
            problem is not None
            and problem.cover_splits == splits
            and problem.fixed == fixed
            and problem.formulation == spec.formulation
        )
        first = (
            problem
            if reuse
            else Problem40(formulation=spec.formulation, fixed=fixed, cover_splits=splits)
        )
        pending = ladder(spec, solver, solver_options)
        search = search_rate(first, spec, pending[0], kappa)
        tried.append(
            f"{splits}x{splits} cover: rate search, {len(search.solves)} solves, "
            + (f"best kappa = {search.kappa:.6g}" if math.isfinite(search.mu) else "none feasible")
        )
        if not math.isfinite(search.mu):
            break  # a finer cover is a subset of this one: it is asked only to certify
        kappa = search.kappa
        problems = {spec.formulation: first}

        def build(form: str, splits: int = splits) -> Problem40:
            return Problem40(formulation=form, fixed=fixed, cover_splits=splits)

        try:
            result = _run_ladder(  # the answer of this cover replaces a coarser one's
                spec,
                pending,
                problems,
                build,
                t0,
                False,
                kappa=search.kappa,
                tried=tried,
                compile_s=search.compile_s,
                first=search.outcome,
            )
        except (DesignInfeasible, SolverFailed):
            if result is None:
                raise
            break
        info = robust.RobustSynthesis(
            slip_estimate_error=float(spec.slip_estimate_error),
            cover_splits=splits,
            cover_boxes=splits * splits,
            kappa=float(search.kappa),
            rate_solves=len(search.solves),
        )
        result = dataclasses.replace(result, robust=info, total_s=time.perf_counter() - t0)
        if result.certificate.passed:
            return result
        tried[-1] += " but fails the certificate"
    if result is not None:
        return result
    raise _robust_infeasible(spec, tried)


def _robust_infeasible(spec: DesignSpec, tried: list[str]) -> DesignInfeasible:
    """No rate of the search gives the robust problem a solution on any synthesis cover."""
    delta = spec.slip_estimate_error
    msg = (
        f"the robust problem (40) at design.slip_estimate_error = {delta:g} has no solution for "
        f"any S-procedure rate searched (tried {'; '.join(tried)})"
    )
    return DesignInfeasible(msg, ("slip_estimate_error",), "a smaller slip_estimate_error")


def _after_crash(pending: list[Attempt], crashed: str) -> list[Attempt]:
    """``pending`` with its ``after_crash`` rungs in another form than the one that crashed
    moved to the front: the delta form crashes where mu grows without bound, i.e. mostly on
    infeasible designs, so the shift form is asked for the proof before anything else."""
    first: list[Attempt] = []
    rest: list[Attempt] = []
    for a in pending:
        (first if a.after_crash and a.formulation != crashed else rest).append(a)
    return first + rest


def _infeasible(spec: DesignSpec, attempt: Attempt, diagnose: bool) -> DesignInfeasible:
    """The error for a proof of infeasibility, naming what makes (40) infeasible."""
    solver, options, form = attempt.solver, attempt.options, attempt.formulation
    groups = _diagnose(spec, solver, options, form) if diagnose else ()
    fixes = [" and ".join(_GROUP_FIX[g] for g in c.split("+")) for c in groups]
    if groups:
        why = f"; it becomes feasible {', or '.join(fixes)}"
    elif diagnose:
        why = "; it stays infeasible after relaxing any one or two constraint groups"
    else:
        why = ""
    msg = f"problem (40) is {cp.INFEASIBLE} with {solver}{why}"
    return DesignInfeasible(msg, groups, why.removeprefix("; "))


def _not_optimal(attempt: Attempt, raw: SolveOutcome, tried: list[str]) -> SolverFailed:
    """The error when the last attempt's status is neither optimal nor infeasible."""
    status = raw.status
    mu_txt = f" (mu = {raw.mu:.6g} not trusted)" if raw.mu is not None else ""
    what = (
        "an inaccurate certificate of infeasibility is not a proof; "
        if status == cp.INFEASIBLE_INACCURATE
        else ""
    )
    msg = (
        f"solver {attempt.solver} returned status {status!r}{mu_txt}: {what}only 'optimal' is "
        f"accepted (tried {'; '.join(tried)})"
    )
    return SolverFailed(msg, status, tuple(tried))


def _certified(spec, raw, attempt: Attempt, tried, t0, compile_s) -> SynthesisResult:
    """P, the gains and the certificate of an optimal solve."""
    S = 0.5 * (raw.S + raw.S.T)
    P = np.linalg.inv(S)
    P = 0.5 * (P + P.T)
    Y = raw.Y
    gains = Y @ P  # K_j = Y_j S^-1
    t_cert = time.perf_counter()
    cert = certify(spec, P, raw.mu, gains)
    t1 = time.perf_counter()
    return SynthesisResult(
        spec=spec,
        mu=raw.mu,
        S=S,
        P=P,
        gains=gains,
        Y=Y,
        vertices=np.array(spec.vertices),
        solver=attempt.solver,
        status=raw.status,
        solver_options=dict(attempt.options),
        attempts=tried,
        compile_s=compile_s,
        solve_s=raw.solve_s,
        certificate_s=t1 - t_cert,
        total_s=t1 - t0,
        certificate=cert,
    )
