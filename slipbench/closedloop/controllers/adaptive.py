"""The paper's adaptive law (42)-(44): u = K(gamma) e, wheels by (15)(16); its numpy forms
(:class:`Adaptive`, :class:`AdaptiveLP`) and the compiled kernel's (:func:`adaptive_kernel`,
:func:`adaptive_lp_kernel`), side by side."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from slipbench.closedloop.controllers.base import Command, ControllerContext
from slipbench.closedloop.controllers.registry import register
from slipbench.closedloop.engine.inlined import inlined
from slipbench.closedloop.engine.laws import (
    E0,
    E1,
    E2,
    EST0,
    EST1,
    O0,
    O1,
    O2,
    O3,
    SCRATCH,
    KernelLaw,
    kernel_law,
)
from slipbench.closedloop.engine.maths import clip
from slipbench.design.law import scheduled_command
from slipbench.design.model import ModelKind, alpha, lpv_A
from slipbench.design.scheduling import (
    LPTable,
    exact_lp_weights_at,
    lp_weights,
    multilinear_weights,
)
from slipbench.errors import UsageError
from slipbench.fields import StrictModel

__all__ = [
    "Adaptive",
    "AdaptiveLP",
    "AdaptiveParams",
    "adaptive_kernel",
    "adaptive_lp_kernel",
    "lp_weights_batch",
]

# the kernel laws' own rows of the scratch V (slipbench.closedloop.engine.laws)
K0 = SCRATCH  # K0 .. K0 + 5: the gain K(gamma) of each run
WV = SCRATCH + 6  # WV .. WV + 15: vertex weights


class AdaptiveParams(StrictModel):
    """The paper's adaptive law (42)-(44) takes no parameters beyond the artefact."""


@dataclass(frozen=True, eq=False)
class Adaptive:
    """``K(gamma) = sum_j lambda_j(gamma) K_j`` with the unique multilinear weights of
    ``gamma = (v_r^ref, v_l^ref, i_r_est, i_l_est)`` in the box Gamma.

    The same computation as the deployed :class:`slipbench.design.law.Law`, without its
    saturation (the simulator saturates and counts).

    Parameters
    ----------
    gains : (16, 2, 3) array
        Vertex gains from the artefact.
    vertices : (16, 4) array
        Gamma vertices (the box is ``vertices[0]`` .. ``vertices[-1]``).
    wheel_base : float
        b [m].
    """

    gains: NDArray
    vertices: NDArray
    wheel_base: float
    name: str = "adaptive"
    _flat: NDArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_flat", np.asarray(self.gains, dtype=float).reshape(-1, 6))

    def gamma(self, ref: NDArray, slip_est: NDArray) -> NDArray:
        """Stack the scheduling parameter, (n, 4)."""
        slip_est = np.asarray(slip_est, dtype=float)
        ref = np.broadcast_to(np.asarray(ref, dtype=float), slip_est.shape)
        return np.concatenate([ref, slip_est], axis=-1)

    def weights(self, gamma: NDArray) -> NDArray:
        """Scheduling weights lambda(gamma), (n, 16)."""
        return multilinear_weights(gamma, self.vertices[0], self.vertices[-1])

    def kernel_law(self) -> KernelLaw | None:
        """The compiled kernel's description of this law (None for a subclass, which may
        change it)."""
        if type(self) is not Adaptive:
            return None
        return KernelLaw.of("adaptive", flat=self._flat, lo=self.vertices[0], hi=self.vertices[-1])

    def __call__(self, e: NDArray, ref: NDArray, slip_est: NDArray) -> Command:
        gamma = self.gamma(ref, slip_est)
        e = np.asarray(e, dtype=float)
        wheels, u = scheduled_command(
            self.weights(gamma), self._flat, e, gamma[:, :2], gamma[:, 2:], self.wheel_base
        )
        return Command(wheels, u)


@dataclass(frozen=True, eq=False)
class AdaptiveLP(Adaptive):
    """The same law with lambda a vertex solution of the paper's LP (42).

    The LP's solution is not unique; :func:`~slipbench.design.scheduling.exact_lp_weights`
    constructs one basic feasible solution exactly, batched, continuous in gamma (the barycentric
    coordinates in a fixed triangulation of the LP points).  ``solver="highs"`` solves one LP per
    run and step with HiGHS instead (some vertex of the solution set; the paper's on-line cost).
    """

    sample_time: float = 0.1
    model: ModelKind = "paper"
    name: str = "adaptive_lp"
    solver: str = "exact"
    _A_vertices: NDArray = field(init=False, repr=False)
    _table: LPTable = field(init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        A = lpv_A(self.vertices, self.wheel_base, self.sample_time, self.model)
        object.__setattr__(self, "_A_vertices", A)
        object.__setattr__(self, "_table", LPTable(A))

    def kernel_law(self) -> KernelLaw | None:
        """The compiled kernel's description of this law: the gains and the LP's
        triangulation; None for the HiGHS variant or a degenerate LP table (a segment)."""
        table = self._table
        if self.solver != "exact" or table.simplices.shape[1] != 3:
            return None
        model = 0.0 if self.model == "paper" else 1.0
        return KernelLaw.of(
            "adaptive_lp",
            scalars=(0.0, 0.0, self.sample_time, model),
            flat=self._flat,
            lo=self.vertices[0],
            hi=self.vertices[-1],
            origin=table.origin,
            inverse=table.inverse,
            simplices=table.simplices,
        )

    def weights(self, gamma: NDArray) -> NDArray:
        if self.solver == "highs":
            A = lpv_A(gamma, self.wheel_base, self.sample_time, self.model)
            return lp_weights(A, self._A_vertices)
        T = self.sample_time  # the two entries of A_gamma that (42) matches, without A itself
        points = np.stack(
            [T * alpha(gamma, self.wheel_base, self.model), T * 0.5 * (gamma[:, 0] + gamma[:, 1])],
            axis=-1,
        )
        return exact_lp_weights_at(points, self._table)


@inlined
def weighted_command(law, V, m, b, r0, r1):
    """Rows O0..O3 from the vertex weights in rows WV..: K(gamma) = the weighted sum of the
    vertex gains ``law.flat``, vertex by vertex, u = K(gamma) e and the wheels (15)(16)."""
    flat = law.flat
    for c in range(6):
        for j in range(m):
            V[K0 + c, j] = 0.0
    for v in range(16):
        f0, f1, f2 = flat[v, 0], flat[v, 1], flat[v, 2]
        f3, f4, f5 = flat[v, 3], flat[v, 4], flat[v, 5]
        for j in range(m):
            w = V[WV + v, j]
            V[K0, j] += w * f0
            V[K0 + 1, j] += w * f1
            V[K0 + 2, j] += w * f2
            V[K0 + 3, j] += w * f3
            V[K0 + 4, j] += w * f4
            V[K0 + 5, j] += w * f5
    for j in range(m):
        e0, e1, e2 = V[E0, j], V[E1, j], V[E2, j]
        s0, s1 = V[EST0, j], V[EST1, j]
        u0 = V[K0, j] * e0 + V[K0 + 1, j] * e1 + V[K0 + 2, j] * e2
        u1 = V[K0 + 3, j] * e0 + V[K0 + 4, j] * e1 + V[K0 + 5, j] * e2
        half = 0.5 * b * u1
        V[O0, j] = (r0 - u0 - half) / (1.0 - s0)
        V[O1, j] = (-r1 + u0 - half) / (-1.0 + s1)
        V[O2, j] = u0
        V[O3, j] = u1


@kernel_law("adaptive")
def adaptive_kernel(law, V, m, b, r0, r1):
    """The kernel law of :class:`Adaptive` (see :mod:`slipbench.closedloop.engine.laws`): the
    multilinear weights of gamma in the box (``law.lo``, ``law.hi``), then
    :func:`weighted_command`.  Each run's (t2, t3) is computed once, into rows K0, K0 + 1
    (free until :func:`weighted_command` sums the gain there), not in each vertex's loop."""
    lo, hi = law.lo, law.hi
    w0 = hi[0] - lo[0]
    w1 = hi[1] - lo[1]
    t0 = clip((r0 - lo[0]) / w0, 0.0, 1.0) if w0 > 0 else 0.0
    t1 = clip((r1 - lo[1]) / w1, 0.0, 1.0) if w1 > 0 else 0.0
    w2 = hi[2] - lo[2]
    w3 = hi[3] - lo[3]
    # selects, not branches: a division by 1.0 stands in when a side of the box is empty
    on2, on3 = w2 > 0, w3 > 0
    d2, d3 = (w2 if on2 else 1.0), (w3 if on3 else 1.0)
    for j in range(m):
        t2 = clip((V[EST0, j] - lo[2]) / d2, 0.0, 1.0)
        t3 = clip((V[EST1, j] - lo[3]) / d3, 0.0, 1.0)
        V[K0, j] = t2 if on2 else 0.0
        V[K0 + 1, j] = t3 if on3 else 0.0
    for v in range(16):  # vertex v = b0 b1 b2 b3 (b0 the most significant): t or 1 - t
        f0 = t0 if (v >> 3) & 1 else 1.0 - t0
        f1 = t1 if (v >> 2) & 1 else 1.0 - t1
        f01 = f0 * f1
        up2 = (v >> 1) & 1
        up3 = v & 1
        for j in range(m):
            t2, t3 = V[K0, j], V[K0 + 1, j]
            f2 = t2 if up2 else 1.0 - t2
            f3 = t3 if up3 else 1.0 - t3
            V[WV + v, j] = (f01 * f2) * f3
    weighted_command(law, V, m, b, r0, r1)


@kernel_law("adaptive_lp")
def adaptive_lp_kernel(law, V, m, b, r0, r1):
    """The kernel law of :class:`AdaptiveLP` (see :mod:`slipbench.closedloop.engine.laws`):
    the LP's weights, barycentric in the first triangle of ``law``'s triangulation that holds
    the run's LP point (all NaN outside it; ``law.scalars`` = (0, 0, T, model: 0 paper, 1
    jacobian)), then :func:`weighted_command`."""
    v_ref = 0.5 * (r0 + r1)
    w_ref = (r0 - r1) / b
    for v in range(16):
        for j in range(m):
            V[WV + v, j] = 0.0
    T = law.scalars[2]
    paper = law.scalars[3] == 0.0  # alpha_r of the paper, else the Jacobian's omega_ref
    origin, inverse, simplices = law.origin, law.inverse, law.simplices
    for j in range(m):
        V[K0, j] = 0.0  # found: 1 once a triangle holds the run's LP point
    for tt in range(simplices.shape[0]):
        ox, oy = origin[tt, 0], origin[tt, 1]
        i00, i01 = inverse[tt, 0, 0], inverse[tt, 0, 1]
        i10, i11 = inverse[tt, 1, 0], inverse[tt, 1, 1]
        v0, v1, v2 = simplices[tt, 0], simplices[tt, 1], simplices[tt, 2]
        for j in range(m):
            s0, s1 = V[EST0, j], V[EST1, j]
            a = (r0 * (1.0 - s0) - r1 * (1.0 - s1)) / b if paper else w_ref
            rx = T * a - ox
            ry = T * v_ref - oy
            l1 = i00 * rx + i01 * ry
            l2 = i10 * rx + i11 * ry
            l0 = 1.0 - l1 - l2
            take = (V[K0, j] == 0.0) & (l0 >= -1e-12) & (l1 >= -1e-12) & (l2 >= -1e-12)
            l0 = max(l0, 0.0)
            l1 = max(l1, 0.0)
            l2 = max(l2, 0.0)
            tot = l0 + l1 + l2
            V[WV + v0, j] = l0 / tot if take else V[WV + v0, j]
            V[WV + v1, j] = l1 / tot if take else V[WV + v1, j]
            V[WV + v2, j] = l2 / tot if take else V[WV + v2, j]
            V[K0, j] = 1.0 if take else V[K0, j]
    for v in range(16):
        for j in range(m):
            V[WV + v, j] = V[WV + v, j] if V[K0, j] != 0.0 else np.nan
    weighted_command(law, V, m, b, r0, r1)


@inlined
def triangle_weights(px, py, origin, inverse, simplices, out, at):
    """lambda of (42) at the LP point (px, py): barycentric weights in the first triangle of
    the hull's fan that holds it (scheduling.exact_lp_weights_at), written to out[at + j];
    all NaN outside the hull.  out[at:at + n] must be zero on entry."""
    for tt in range(simplices.shape[0]):
        rx = px - origin[tt, 0]
        ry = py - origin[tt, 1]
        l1 = inverse[tt, 0, 0] * rx + inverse[tt, 0, 1] * ry
        l2 = inverse[tt, 1, 0] * rx + inverse[tt, 1, 1] * ry
        l0 = 1.0 - l1 - l2
        if l0 >= -1e-12 and l1 >= -1e-12 and l2 >= -1e-12:
            l0 = max(l0, 0.0)
            l1 = max(l1, 0.0)
            l2 = max(l2, 0.0)
            tot = l0 + l1 + l2
            out[at + simplices[tt, 0]] = l0 / tot
            out[at + simplices[tt, 1]] = l1 / tot
            out[at + simplices[tt, 2]] = l2 / tot
            return
    for j in range(16):
        out[at + j] = np.nan


def lp_weights_batch(points, origin, inverse, simplices, out):
    """lambda of (42) for each LP point (m, 2) into out (m, 16), the kernel's construction
    batched (the compiled twin of scheduling.exact_lp_weights_at, for 16 vertices): call it
    compiled, ``slipbench.closedloop.engine.compiler.compiled(lp_weights_batch)``."""
    flat = out.reshape(-1)
    flat[:] = 0.0
    for r in range(points.shape[0]):
        triangle_weights(points[r, 0], points[r, 1], origin, inverse, simplices, flat, 16 * r)


@register(
    "adaptive",
    params=AdaptiveParams,
    rank=40,
    needs_gains=True,
    reads_slip=True,
    certified="scheduled",
    summary="The paper's law (42)-(44), multilinear scheduling weights (certified inside Gamma).",
)
def _adaptive(params: AdaptiveParams, ctx: ControllerContext) -> Adaptive:
    return Adaptive(ctx.gains, ctx.vertices, ctx.wheel_base)


@register(
    "adaptive_lp",
    params=AdaptiveParams,
    rank=50,
    needs_gains=True,
    reads_slip=True,
    summary="The same gains with lambda a vertex solution of the paper's LP (42), constructed "
    "exactly (not certified inside Gamma: the certificate checks the multilinear weights).",
)
def _adaptive_lp(params: AdaptiveParams, ctx: ControllerContext) -> AdaptiveLP:
    return AdaptiveLP(
        ctx.gains, ctx.vertices, ctx.wheel_base, sample_time=ctx.sample_time, model=ctx.model
    )


@register(
    "lmi_fixed",
    params=AdaptiveParams,
    rank=45,
    needs_gains=True,
    reads_slip=True,
    certified="unscheduled",
    summary="Problem (40) with one gain for every vertex (unscheduled, certified by the same "
    "certificate), wheels by (15)(16): what scheduling buys.",
)
def _lmi_fixed(params: AdaptiveParams, ctx: ControllerContext) -> Adaptive:
    if ctx.fixed_gain is None:
        msg = (
            f"controller lmi_fixed: the artefact has no certified unscheduled design "
            f"({ctx.fixed_status}); leave lmi_fixed out of controllers"
        )
        raise UsageError(msg)
    gains = np.broadcast_to(np.asarray(ctx.fixed_gain, dtype=float), (len(ctx.vertices), 2, 3))
    return Adaptive(gains.copy(), ctx.vertices, ctx.wheel_base, name="lmi_fixed")
