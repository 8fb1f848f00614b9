"""What a design still guarantees when the slip it is scheduled on is only an estimate.

The law (42)-(44) schedules its gain and inverts the wheel map (15)(16) with the slip estimate
``i_hat``; the robot slips by ``i``.  With the relative estimate error per wheel

    ``eps_w = (i_w - i_hat_w) / (1 - i_hat_w)``

the virtual input the robot really receives is ``u_true = M(eps) u + c`` with

    ``M(eps) = T_w diag(1 - eps) T_w^-1``,  ``c = T_w diag(eps) v_ref``,
    ``T_w = [[1/2, 1/2], [1/b, -1/b]]``

(the body velocity of wheel speeds ``v`` under slip ``i`` is ``T_w diag(1 - i) v``), so the LPV
error model (14) under the law ``u = K(gamma_hat) e`` is

    ``e+ = Acl(theta) e + w(theta)``,  ``Acl = A(gamma) + B_d M(eps) K(gamma_hat)``,
    ``w = B_d c``,

with ``gamma = (v_ref, i)``, ``gamma_hat = (v_ref, i_hat)`` and ``theta = (v_r, v_l, i_hat_r,
i_hat_l, eps_r, eps_l)``.  ``w`` does not vanish at ``e = 0``: no decrease of ``V = e' P e``
can hold near the origin when ``eps != 0``.  What this module certifies instead, for the LPV model
(14) and not the nonlinear plant:

* **invariance** of ``E(P) = {e' P e <= 1}`` (so the input bound (35) and the state box (37),
  which hold on ``E(P)``, keep holding);
* an **ultimate level** ``r^2``: from ``E(P)``, ``V`` converges into ``{V <= r^2}``;
* the **homogeneous decrease** ``mu'``: ``P - Acl' P Acl >= (Q + K' R K) / mu'`` (the
  guaranteed-cost inequality (21) of the part of the dynamics that is linear in ``e``).

Why checking vertices is enough
-------------------------------
``A(gamma)`` is multi-affine in ``(v_r, v_l, i_r, i_l)`` (``alpha`` of (10) is
``(v_r (1 - i_r) - v_l (1 - i_l)) / b``), ``i = i_hat + eps (1 - i_hat)`` is multi-affine in
``(i_hat, eps)``, ``K(gamma_hat)`` is multilinear (the weights of (43)) and ``M``, ``c`` are affine
in ``eps`` (``c`` bilinear with ``v_ref``): so ``Acl``, ``w`` and ``K`` are multi-affine in
``theta``.  For a fixed ``e``, ``|P^1/2 (Acl e + w)|`` is convex in ``(Acl, w)`` and therefore
convex along each coordinate of ``theta``; a function convex along each coordinate attains its
maximum over a box at a vertex.  The Schur form of the homogeneous inequality,
``[[P - nu Q, Acl' P, nu K' R], [P Acl, P, 0], [nu R K, 0, nu R]] >= 0`` with ``nu = 1 / mu'``,
is affine in ``(Acl, K)``, so holding at the vertices of a box implies it on the box.

The set of ``theta`` that really occurs (``i`` and ``i_hat`` in the design slip range, ``|i -
i_hat| <= delta``) is not a box; :func:`slip_cover` covers it soundly by boxes, one per cell of
a split of each wheel's ``i_hat`` range (finer splits, less conservative).

The exact worst case over the ellipsoid at one ``theta``
---------------------------------------------------------
With ``P = L L'``, ``z = L' e``: ``max_{|z|<=1} |M z + g|^2`` with ``M = L' Acl L^-T`` and
``g = L' w`` (a trust-region problem).  Its Lagrange dual ``min_{tau > lambda_max(M'M)} tau +
g'g + b' (tau I - M'M)^-1 b``, ``b = M' g``, has no gap (S-lemma), and every ``tau`` gives an
upper bound (weak duality), so the value returned is sound whatever the accuracy of the search
for the best ``tau``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slipbench.design.scheduling import blend, multilinear_weights
from slipbench.design.spec import DesignSpec

__all__ = [
    "DEFAULT_SPLITS",
    "InvarianceCheck",
    "RobustSynthesis",
    "SlipAnalysis",
    "SlipCover",
    "analyse",
    "check_invariance",
    "closed_loop",
    "ellipsoid_gain",
    "homogeneous_mu",
    "slip_cover",
    "slip_error_bounds",
    "slip_error_tolerated",
    "true_set_samples",
    "ultimate_level",
    "wheel_transform",
]

#: Cells per wheel of the first cover of the branch and bound (4 x 4 boxes).
DEFAULT_SPLITS = 4
#: Invariance holds when the worst ``(e+)' P (e+)`` over ``E(P)`` is at most ``1 + this``.
INVARIANCE_RTOL = 1e-9
#: Relative resolution of the bisection for the largest tolerated estimate error.
DELTA_RTOL = 1e-3


def wheel_transform(wheel_base: float) -> NDArray:
    """``T_w`` with ``[v, omega] = T_w [v_r, v_l]`` (slip-free body velocity, (3)); (2, 2)."""
    return np.array([[0.5, 0.5], [1.0 / wheel_base, -1.0 / wheel_base]])


def _eps_range(a: NDArray, b: NDArray, lo: float, hi: float, delta: float) -> NDArray:
    """Bounds of ``eps`` over an estimate cell ``[a, b]``; (..., 2) for cells (...,).

    ``eps = (i - i_hat) / (1 - i_hat)`` with ``i in [lo, hi]`` and ``|i - i_hat| <= delta``
    lies in ``[max(lo - b, -delta) / (1 - b), min((hi - a) / (1 - a), delta / (1 - b))]``:
    ``(lo - i_hat) / (1 - i_hat)`` and ``(hi - i_hat) / (1 - i_hat)`` decrease with ``i_hat``
    and ``delta / (1 - i_hat)`` increases.
    """
    e_lo = np.maximum(lo - b, -delta) / (1.0 - b)
    e_hi = np.minimum((hi - a) / (1.0 - a), delta / (1.0 - b))
    return np.stack([e_lo, e_hi], axis=-1)


@dataclass(frozen=True)
class SlipCover:
    """Boxes in ``(i_hat_r, i_hat_l, eps_r, eps_l)`` whose union contains the true set.

    Attributes
    ----------
    delta : float
        Bound on ``|i_w - i_hat_w|`` [-].
    slip_bounds : (2,) array
        Design slip range ``[lo, hi]`` [-].
    hat : (n_boxes, 2, 2) array
        ``[box, wheel, (lo, hi)]`` of ``i_hat`` [-].
    eps : (n_boxes, 2, 2) array
        ``[box, wheel, (lo, hi)]`` of ``eps`` [-] (derived from ``hat``).
    """

    delta: float
    slip_bounds: NDArray
    hat: NDArray
    eps: NDArray

    @classmethod
    def from_cells(cls, slip_bounds: ArrayLike, delta: float, hat: ArrayLike) -> SlipCover:
        """The cover whose boxes are the estimate cells ``hat`` (n, 2, 2)."""
        lo, hi = (float(x) for x in slip_bounds)
        hat = np.asarray(hat, dtype=float).reshape(-1, 2, 2)
        eps = _eps_range(hat[..., 0], hat[..., 1], lo, hi, float(delta))
        return cls(float(delta), np.array([lo, hi]), hat, eps)

    def __len__(self) -> int:
        return len(self.hat)

    def split(self, which: ArrayLike | None = None) -> SlipCover:
        """Halve the estimate cells of the boxes ``which`` (all by default) along both wheels."""
        hat = self.hat if which is None else self.hat[np.asarray(which)]
        mid = hat.mean(axis=-1)
        halves = np.stack(
            [np.stack([hat[..., 0], mid], -1), np.stack([mid, hat[..., 1]], -1)], axis=1
        )  # (n, 2 halves, 2 wheels, 2)
        r, l_ = halves[:, :, 0], halves[:, :, 1]
        children = np.stack(
            [np.stack([r[:, i], l_[:, j]], axis=1) for i in (0, 1) for j in (0, 1)], axis=1
        )
        return SlipCover.from_cells(self.slip_bounds, self.delta, children.reshape(-1, 2, 2))

    def vertices(self, v_ref_bounds: ArrayLike) -> NDArray:
        """The ``2^6`` vertices of every box, ``theta`` rows, shape (n_boxes * 64, 6).

        Columns ``(v_r, v_l, i_hat_r, i_hat_l, eps_r, eps_l)`` [m/s, m/s, -, -, -, -].
        """
        v = np.asarray(v_ref_bounds, dtype=float)
        n = len(self.hat)
        lo = np.concatenate(
            [np.broadcast_to(v[0], (n, 2)), self.hat[:, :, 0], self.eps[:, :, 0]], axis=1
        )
        hi = np.concatenate(
            [np.broadcast_to(v[1], (n, 2)), self.hat[:, :, 1], self.eps[:, :, 1]], axis=1
        )
        theta = lo[:, None, :] + _CORNERS[None, :, :] * (hi - lo)[:, None, :]
        return theta.reshape(-1, 6)


_CORNERS = np.array(np.meshgrid(*[[0.0, 1.0]] * 6, indexing="ij")).reshape(6, -1).T  # (64, 6)


def slip_cover(slip_bounds: ArrayLike, delta: float, splits: int = DEFAULT_SPLITS) -> SlipCover:
    """A sound cover of ``{(i_hat, eps) : i, i_hat in [lo, hi], |i - i_hat| <= delta}`` by
    ``splits**2`` boxes (a uniform split of each wheel's estimate range).

    Parameters
    ----------
    slip_bounds : (2,) array
        Design slip range ``[lo, hi]`` of both wheels [-], ``hi < 1``.
    delta : float
        Estimate error bound [-], ``>= 0``.
    splits : int
        Cells per wheel.
    """
    lo, hi = (float(x) for x in slip_bounds)
    if not (np.isfinite(delta) and delta >= 0):
        msg = f"the slip estimate error bound must be a finite number >= 0, found {delta!r}"
        raise ValueError(msg)
    if not hi < 1.0 or splits < 1:
        msg = f"expected slips below 1 and splits >= 1, found {hi!r} and {splits!r}"
        raise ValueError(msg)
    edges = np.linspace(lo, hi, splits + 1)
    cells = np.stack([edges[:-1], edges[1:]], axis=-1)  # (splits, 2)
    r, l_ = (x.ravel() for x in np.meshgrid(np.arange(splits), np.arange(splits), indexing="ij"))
    return SlipCover.from_cells([lo, hi], delta, np.stack([cells[r], cells[l_]], axis=1))


def true_set_samples(
    v_ref_bounds: ArrayLike, slip_bounds: ArrayLike, delta: float, n: int, seed: int = 0
) -> NDArray:
    """``n`` points of the true set as ``theta`` rows (n, 6), for a dense a-posteriori check.

    A quarter of the points put each estimate error at ``+-delta`` (the boundary, where the
    worst case lies), the rest are uniform in the set; ``v_ref`` is uniform in its box.
    """
    rng = np.random.default_rng(seed)
    v = rng.uniform(*np.asarray(v_ref_bounds, dtype=float), size=(n, 2))
    lo, hi = (float(x) for x in slip_bounds)
    hat = rng.uniform(lo, hi, size=(n, 2))
    err = rng.uniform(-delta, delta, size=(n, 2))
    edge = rng.random(n) < 0.25
    err[edge] = delta * np.sign(err[edge] + (err[edge] == 0))
    i = np.clip(hat + err, lo, hi)
    eps = (i - hat) / (1.0 - hat)
    return np.concatenate([v, hat, eps], axis=1)


def closed_loop(
    spec: DesignSpec, gains: ArrayLike, theta: ArrayLike
) -> tuple[NDArray, NDArray, NDArray]:
    """``Acl``, ``w`` and the law's ``K(gamma_hat)`` of the model under estimated slip.

    Parameters
    ----------
    spec : DesignSpec
        Model, Gamma and T_m.
    gains : (16, 2, 3) array
        Vertex gains ``K_j``.
    theta : (n, 6) array
        ``(v_r, v_l, i_hat_r, i_hat_l, eps_r, eps_l)``.

    Returns
    -------
    Acl : (n, 3, 3) array, w : (n, 3) array [m, m, rad], K : (n, 2, 3) array
    """
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    v, hat, eps = theta[:, :2], theta[:, 2:4], theta[:, 4:6]
    gamma_hat = np.concatenate([v, hat], axis=1)
    K = blend(multilinear_weights(gamma_hat, spec.gamma_lo, spec.gamma_hi), gains)
    slip = hat + eps * (1.0 - hat)
    A = spec.A(np.concatenate([v, slip], axis=1))
    T = wheel_transform(spec.wheel_base)
    M = np.einsum("ij,nj,jk->nik", T, 1.0 - eps, np.linalg.inv(T))
    Acl = A + spec.B @ M @ K
    w = (spec.B @ (T @ (eps * v)[..., None]))[..., 0]
    return Acl, w, K


def _gain_bounds(P: ArrayLike, Acl: NDArray, w: NDArray, level: float) -> tuple[NDArray, NDArray]:
    """Upper (dual) and lower (primal) bounds of :func:`ellipsoid_gain`'s maximum; (n,) each."""
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        return _gain_bounds_raw(np.asarray(P, dtype=float), Acl, w, level)


def _gain_bounds_raw(P: NDArray, Acl: NDArray, w: NDArray, level: float):
    # near the hard case tau - lam_max is ~1e-13 and its cube underflows: the Newton step is 0
    L = np.linalg.cholesky(0.5 * (P + P.T))
    Linv = np.linalg.inv(L)
    M = L.T @ Acl @ Linv.T
    g = (L.T @ w[..., None])[..., 0] / np.sqrt(level)
    Mt = np.swapaxes(M, -1, -2)
    H = Mt @ M
    lam, U = np.linalg.eigh(0.5 * (H + np.swapaxes(H, -1, -2)))
    beta = np.einsum("nji,nj->ni", U, (Mt @ g[..., None])[..., 0])
    beta2 = beta**2
    gg = np.einsum("ni,ni->n", g, g)
    lam_max = lam[:, -1]
    scale = np.maximum(np.abs(lam_max), 1.0)
    lo = lam_max + 1e-13 * scale
    hi = lam_max + np.sqrt(beta2.sum(axis=1)) + 1e-9 * scale

    def slope(tau: NDArray) -> NDArray:  # phi'(tau), increasing and concave on (lam_max, inf)
        return 1.0 - (beta2 / (tau[:, None] - lam) ** 2).sum(axis=1)

    for _ in range(12):
        mid = 0.5 * (lo + hi)
        neg = slope(mid) < 0
        lo, hi = np.where(neg, mid, lo), np.where(neg, hi, mid)
    tau = lo
    for _ in range(8):  # Newton from the left of the root stays left of it (phi' is concave)
        s = slope(tau)
        ds = 2.0 * (beta2 / (tau[:, None] - lam) ** 3).sum(axis=1)
        step = np.where((s < 0) & (ds > 0), -s / np.where(ds > 0, ds, 1.0), 0.0)
        tau = np.minimum(tau + step, hi)

    def phi(t: NDArray) -> NDArray:
        return t + gg + (beta2 / (t[:, None] - lam)).sum(axis=1)

    upper = np.minimum(phi(tau), phi(hi))  # every tau > lam_max bounds the maximum (weak duality)
    # primal point: z(tau) = (tau I - H)^-1 b, scaled onto the sphere, or completed with the top
    # eigenvector when it falls inside (the "hard case" of the trust-region problem)
    coef = beta / (tau[:, None] - lam)
    top = U[:, :, -1]
    full = np.einsum("nij,nj->ni", U, coef)
    rest = np.einsum("nij,nj->ni", U[:, :, :-1], coef[:, :-1])  # orthogonal to top
    n_full, n_rest = np.linalg.norm(full, axis=1), np.linalg.norm(rest, axis=1)
    t = np.sqrt(np.maximum(1.0 - n_rest**2, 0.0))[:, None]
    inside = (n_rest <= 1.0)[:, None]
    on = np.where((n_full > 0)[:, None], full / np.where(n_full > 0, n_full, 1.0)[:, None], top)
    candidates = [on, np.where(inside, rest + t * top, on), np.where(inside, rest - t * top, on)]
    lower = np.max(
        [
            np.einsum("ni,ni->n", r, r)
            for r in (np.einsum("nij,nj->ni", M, z) + g for z in candidates)
        ],
        axis=0,
    )
    return upper, lower


def ellipsoid_gain(P: ArrayLike, Acl: NDArray, w: NDArray, level: float = 1.0) -> NDArray:
    """A sound upper bound of ``max {(Acl e + w)' P (Acl e + w) / level : e' P e <= level}``.

    Batched over the leading axis of ``Acl`` (n, 3, 3) and ``w`` (n, 3); returns (n,).  The
    ellipsoid ``{V <= level}`` is invariant at a ``theta`` when the value is <= 1.  Tight to the
    accuracy of the search for the dual variable (see the module docstring).
    """
    return _gain_bounds(P, Acl, w, level)[0]


@dataclass(frozen=True)
class InvarianceCheck:
    """Outcome of :func:`check_invariance`.

    Attributes
    ----------
    certified : bool
        Every box of ``cover`` has all its vertices at a gain <= ``1 + INVARIANCE_RTOL``.
    refuted : bool
        A point of the true set (``counterexample``) maps a point of the ellipsoid outside it.
    cover : SlipCover
        The refined cover (the boxes that passed, and those still failing at the depth limit).
    worst_gain : float
        Largest gain over ``cover``'s vertices [-].
    counterexample : (6,) array or None
        ``theta`` of a refutation.
    """

    certified: bool
    refuted: bool
    cover: SlipCover
    worst_gain: float
    counterexample: NDArray | None = None


def check_invariance(
    spec: DesignSpec,
    P: ArrayLike,
    gains: ArrayLike,
    delta: float,
    *,
    level: float = 1.0,
    splits: int = DEFAULT_SPLITS,
    depth: int = 6,
) -> InvarianceCheck:
    """Certify or refute that ``{e' P e <= level}`` is invariant when ``|i - i_hat| <= delta``.

    Branch and bound on the estimate cells: a box whose vertices all pass is kept; a failing box
    is halved along both wheels, up to ``depth`` times.  Before each split, the worst vertex of
    every failing box is moved into the true set and checked as a point with a primal lower
    bound: a value above one there refutes invariance.  Neither certified nor refuted means the
    depth ran out (treat as not certified).
    """
    cover = slip_cover(spec.slip_bounds, delta, splits)
    done: list[NDArray] = []
    worst_done = -np.inf  # the largest gain over the vertices of the boxes kept so far
    lo_s, hi_s = (float(x) for x in spec.slip_bounds)
    for step in range(depth + 1):
        theta = cover.vertices(spec.v_ref_bounds)
        Acl, w, _ = closed_loop(spec, gains, theta)
        q = ellipsoid_gain(P, Acl, w, level).reshape(len(cover), -1)
        bad = q.max(axis=1) > 1.0 + INVARIANCE_RTOL
        done.append(cover.hat[~bad])
        worst_done = max(worst_done, float(q[~bad].max(initial=-np.inf)))
        if not bad.any():
            final = SlipCover.from_cells(spec.slip_bounds, delta, np.concatenate(done))
            return InvarianceCheck(True, False, final, worst_done)
        worst = theta.reshape(len(cover), -1, 6)[bad, q[bad].argmax(axis=1)]
        hat, eps = worst[:, 2:4], worst[:, 4:6]
        slip = np.clip(
            hat + eps * (1.0 - hat), np.maximum(hat - delta, lo_s), np.minimum(hat + delta, hi_s)
        )
        point = np.concatenate([worst[:, :4], (slip - hat) / (1.0 - hat)], axis=1)
        Acl, w, _ = closed_loop(spec, gains, point)
        low = _gain_bounds(P, Acl, w, level)[1]
        if (low > 1.0 + 1e-7).any():
            final = SlipCover.from_cells(
                spec.slip_bounds, delta, np.concatenate([*done, cover.hat[bad]])
            )
            k = int(low.argmax())
            return InvarianceCheck(False, True, final, float(q.max()), point[k])
        if step < depth:
            cover = cover.split(np.flatnonzero(bad))
    final = SlipCover.from_cells(spec.slip_bounds, delta, np.concatenate([*done, cover.hat[bad]]))
    return InvarianceCheck(False, False, final, float(q.max()))


def ultimate_level(P: ArrayLike, Acl: NDArray, w: NDArray, rtol: float = 1e-6) -> float:
    """The smallest level ``r^2`` with ``{V <= rho}`` invariant for every ``rho`` in ``[r^2, 1]``.

    ``psi(rho) = rho * max ellipsoid_gain(level=rho)`` bounds ``V(e+)`` over ``V(e) <= rho`` and
    ``psi(rho) / rho`` does not increase with ``rho``; when ``psi(1) <= 1``, ``V_k <= psi^k(1)``
    decreases to the fixed point ``r^2``.  Returns ``inf`` when ``E(P)`` itself is not
    invariant and 0 when there is no constant term.
    """

    def ok(level: float) -> bool:
        return bool(ellipsoid_gain(P, Acl, w, level).max() <= 1.0 + INVARIANCE_RTOL)

    if not ok(1.0):
        return float("inf")
    if not np.any(w):
        return 0.0
    lo, hi = 1e-300, 1.0
    if ok(lo):
        return 0.0
    while hi - lo > rtol * hi:  # bisection in log space (the level spans many decades)
        mid = np.sqrt(lo * hi) if hi / lo > 4 else 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return float(hi)


def homogeneous_mu(P: ArrayLike, Acl: NDArray, K: NDArray, Q: ArrayLike, R: ArrayLike) -> float:
    """The smallest ``mu'`` with ``mu' (P - Acl' P Acl) >= Q + K' R K`` at every row; inf if none.

    This is (21) for the part of the dynamics linear in ``e``, with ``V = mu' e' P e``.
    """
    P = np.asarray(P, dtype=float)
    D = P - np.swapaxes(Acl, -1, -2) @ P @ Acl
    D = 0.5 * (D + np.swapaxes(D, -1, -2))
    C = np.asarray(Q, dtype=float) + np.swapaxes(K, -1, -2) @ np.asarray(R, dtype=float) @ K
    if np.linalg.eigvalsh(D)[:, 0].min() <= 0:
        return float("inf")
    L = np.linalg.cholesky(D)
    Li = np.linalg.inv(L)
    G = Li @ C @ np.swapaxes(Li, -1, -2)
    return float(np.linalg.eigvalsh(0.5 * (G + np.swapaxes(G, -1, -2)))[:, -1].max())


@dataclass(frozen=True)
class SlipAnalysis:
    """What a design guarantees at a bound ``delta`` on the slip-estimate error.

    Attributes
    ----------
    delta : float
        ``|i - i_hat| <= delta`` per wheel [-].
    boxes : int
        Boxes of the refined cover the figures were computed on.
    invariant : bool
        ``E(P)`` is certified invariant for the LPV model (14) under every such estimate.
    refuted : bool
        A counterexample to the invariance was found (else, when not invariant, undecided).
    worst_gain : float
        Largest ``max_{E(P)} (e+)' P (e+)`` over the cover's vertices [-] (<= 1 when invariant).
    ultimate_level : float
        ``r^2``: from ``E(P)``, ``e' P e`` converges into ``[0, r^2]`` (inf when not invariant).
    mu_homogeneous : float
        ``mu'`` of the homogeneous decrease (inf when ``P - Acl' P Acl`` is not positive definite
        somewhere).
    """

    delta: float
    boxes: int
    invariant: bool
    refuted: bool
    worst_gain: float
    ultimate_level: float
    mu_homogeneous: float

    def to_attrs(self) -> dict[str, float | int | bool]:
        """Flat mapping for HDF5 attributes and JSON."""
        return {
            "slip_error": self.delta,
            "cover_boxes": self.boxes,
            "invariant": self.invariant,
            "refuted": self.refuted,
            "worst_gain": self.worst_gain,
            "ultimate_level": self.ultimate_level,
            "mu_homogeneous": self.mu_homogeneous,
        }


def analyse(
    spec: DesignSpec, P: ArrayLike, gains: ArrayLike, delta: float, *, depth: int = 6
) -> SlipAnalysis:
    """Invariance, ultimate level and homogeneous decrease of ``(P, K_j)`` at ``delta``.

    The level and ``mu'`` are computed on the vertices of the cover that
    :func:`check_invariance` refined for ``E(P)`` (sound; finer covers could only lower them).
    """
    check = check_invariance(spec, P, gains, delta, depth=depth)
    Acl, w, K = closed_loop(spec, gains, check.cover.vertices(spec.v_ref_bounds))
    return SlipAnalysis(
        delta=float(delta),
        boxes=len(check.cover),
        invariant=check.certified,
        refuted=check.refuted,
        worst_gain=check.worst_gain,
        ultimate_level=ultimate_level(P, Acl, w) if check.certified else float("inf"),
        mu_homogeneous=homogeneous_mu(P, Acl, K, spec.Q, spec.R),
    )


def slip_error_bounds(
    spec: DesignSpec, P: ArrayLike, gains: ArrayLike, *, depth: int = 6
) -> tuple[float, float]:
    """``(delta*, delta_refuted)``: the largest estimate error bound certified for the
    invariance of ``E(P)``, and the smallest at which a counterexample was found (inf if none).

    Bisection to a relative resolution of :data:`DELTA_RTOL` over ``[0, hi - lo]`` (a bound at
    the slip range's width admits every estimate in the range, so ``delta*`` is capped there).
    ``delta*`` is 0 when even exact slip knowledge does not make ``E(P)`` invariant.  The true
    tolerance lies in ``[delta*, delta_refuted]``; an undecided check counts as not certified.
    """
    width = float(spec.slip_bounds[1] - spec.slip_bounds[0])
    refuted = float("inf")

    def ok(delta: float) -> bool:
        nonlocal refuted
        check = check_invariance(spec, P, gains, delta, depth=depth)
        if check.refuted:
            refuted = min(refuted, delta)
        return check.certified

    if not ok(0.0):
        return 0.0, refuted
    if width <= 0 or ok(width):
        return width, refuted
    lo, hi = 0.0, width
    while hi - lo > DELTA_RTOL * max(hi, 1e-12):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo, refuted


@dataclass(frozen=True)
class RobustSynthesis:
    """How a robust design (``design.slip_estimate_error > 0``) was synthesised.

    Attributes
    ----------
    slip_estimate_error : float
        ``delta`` [-].
    cover_splits, cover_boxes : int
        Cells per wheel of the synthesis cover (:func:`slip_cover`) and its number of boxes
        (the LMIs hold at its ``64 cover_boxes`` vertices).
    kappa : float
        The S-procedure rate of the invariance LMI, ``V(e+) - 1 <= kappa (V(e) - 1)`` [-].
    rate_solves : int
        Solves of the rate search.
    """

    slip_estimate_error: float
    cover_splits: int
    cover_boxes: int
    kappa: float
    rate_solves: int

    #: Prefix of its attributes in the artefact's root.
    PREFIX = "robust_"

    def to_attrs(self) -> dict[str, float | int]:
        """Flat mapping for HDF5 attributes (keys with :attr:`PREFIX`) and JSON."""
        return {
            f"{self.PREFIX}slip_estimate_error": self.slip_estimate_error,
            f"{self.PREFIX}cover_splits": int(self.cover_splits),
            f"{self.PREFIX}cover_boxes": int(self.cover_boxes),
            f"{self.PREFIX}kappa": self.kappa,
            f"{self.PREFIX}rate_solves": int(self.rate_solves),
        }

    @classmethod
    def from_attrs(cls, attrs: dict) -> RobustSynthesis | None:
        """The record stored by :meth:`to_attrs` (None when ``attrs`` holds none)."""
        p = cls.PREFIX
        if f"{p}kappa" not in attrs:
            return None
        return cls(
            float(attrs[f"{p}slip_estimate_error"]),
            int(attrs[f"{p}cover_splits"]),
            int(attrs[f"{p}cover_boxes"]),
            float(attrs[f"{p}kappa"]),
            int(attrs[f"{p}rate_solves"]),
        )


def slip_error_tolerated(spec: DesignSpec, P: ArrayLike, gains: ArrayLike) -> float:
    """``delta*`` of :func:`slip_error_bounds`: the certified tolerance [-]."""
    return slip_error_bounds(spec, P, gains)[0]
