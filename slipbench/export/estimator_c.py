"""C99 export of a slip estimator beside the law: ``<prefix>_estimator.h`` / ``.c``, its test
vectors and its test program (the law's Makefile and CMake build them, :mod:`.c`).

One step function of fixed size: the state is a struct the caller owns (the history of the
speed source's latency a ring of ``L + 1`` slots), nothing is allocated, there are no mutable
globals, only ``<math.h>`` is included (the test program also ``<stdio.h>`` and
``<string.h>``), and every number is a ``static const``.  The step computes what the numpy
``step`` of :mod:`slipbench.closedloop.estimators.ekf` or ``.interval`` computes, in the same
order of operations, with the same constants (each computed here as the numpy step computes
it), so the double build matches it to round-off; the test vectors (:mod:`.estimator_vectors`)
check that on the target.  One addition: a non-finite input that the step would use (an
encoder speed, a fresh gyro value, a valid speed) is refused, the state left as it was, and
the estimate and half-width are NaN (flag :data:`~.estimator_vectors.FLAG_NONFINITE`).
"""

from __future__ import annotations

import textwrap
from pathlib import Path

from slipbench.export.c import _lit, _rows
from slipbench.export.estimator_vectors import (
    FLAG_INCONSISTENT,
    FLAG_NONFINITE,
    FLAG_UNOBSERVABLE,
    MIN_DROPOUT,
    PHASES,
    EstimatorVectors,
    make_estimator_vectors,
)
from slipbench.export.estimatordata import PARAMETER_UNITS, EstimatorData
from slipbench.export.lawdata import LawData
from slipbench.io import write_text

__all__ = ["FLOAT_TOLERANCE", "estimator_files", "write_estimator_c"]

#: The float build's tolerance on the estimate and half-width, relative to 1 + |value| (the
#: double build's is 1e-12).  Measured (tests/export/test_estimator_c.py): 1.5e-7 for both
#: estimators on two sensor sets, with every flag equal.
FLOAT_TOLERANCE = 1e-5


def _wrapped(*paragraphs: str) -> str:
    """Paragraphs as the lines of a C comment, at most 92 characters wide."""
    blocks = [textwrap.wrap(text, 88, break_on_hyphens=False) for text in paragraphs]
    return "\n *\n".join("\n".join(f" * {line}" for line in block) for block in blocks)


def _provenance(est: EstimatorData, law: LawData, prefix: str, precision: str) -> str:
    p = law.provenance
    s = est.sensors
    params = "\n".join(
        f" *   {k} = {v!r} [{PARAMETER_UNITS[k]}]" for k, v in vars(est.params).items()
    )
    guarantee = (
        "Its interval holds the true slip in every sample while the sensor errors stay within "
        "the bounds above and each slip changes by at most slip_rate T_m a sample; the "
        "rounding margin covers a double build (a float build matches the simulator to its "
        "tolerance but rounds by more than the margin). Flags: 1, the sample could not pin "
        "both slips (the interval grew); 2, the measurements contradicted the interval at some "
        "sample (an assumption broke: the guarantee is void until re-initialised)."
        if est.name == "interval"
        else "The half-width is n_sigma standard deviations: a statistical bound, not a guarantee."
    )
    return f"""/*
{
        _wrapped(
            f"slipbench slip estimator '{est.name}', exported as C99 ({precision}) beside the law "
            f"of config '{p['config_name']}' (config_sha256 {p['config_sha256']}); slipbench "
            f"{p['slipbench_version']}, created {p['created_utc']}; see docs/guide/estimators.md."
        )
    }
 * Parameters (slipbench.closedloop.estimators.{est.name}):
{params}
{
        _wrapped(
            f"Sensors: encoders of {s.encoders.counts_per_revolution} counts/rev on wheels of "
            f"r = {s.encoders.wheel_radius!r} m; a gyro at {s.gyro.rate!r} Hz; a speed source at "
            f"{s.speed_source.rate!r} Hz, {s.speed_source.latency} samples late.",
            guarantee,
            "The simulator's oracle estimator reads the true slip, which a robot does not have: "
            "nothing of it runs on a robot, so it is never exported.",
            f"Units: m, s, rad, m/s; slips are dimensionless; right wheel first. Call "
            f"{prefix}_estimator_step once per control sample k with the measurements of that "
            f"sample (the struct below); its estimate is the slip of sample k, the law's slip_est "
            f"from sample k + 1 on.",
        )
    }
 */"""


def _header(est: EstimatorData, law: LawData, prefix: str, precision: str) -> str:
    P = prefix.upper()
    slots = est.params.latency + 1
    if est.name == "ekf":
        state = f"""    {prefix}_real slip[2]; /* the estimate (i_r, i_l) [-] */
    {prefix}_real cov[2][2]; /* its covariance P [-] */
    {prefix}_real history_speed[{P}_ESTIMATOR_SLOTS][2]; /* the last L + 1 encoder speeds */
    int slot; /* the ring slot of the next sample */"""
    else:
        state = f"""    {prefix}_real lo[2], hi[2]; /* the interval of each slip [-] */
    int unobservable; /* the last sample could not pin both slips */
    int inconsistent; /* the measurements contradicted the interval at some sample */
    {prefix}_real history_speed[{P}_ESTIMATOR_SLOTS][2]; /* the last L + 1 encoder speeds */
    {prefix}_real history_gyro[{P}_ESTIMATOR_SLOTS]; /* and gyro values */
    int history_gyro_samples[{P}_ESTIMATOR_SLOTS]; /* and gyro sample counts */
    int slot; /* the ring slot of the next sample */"""
    return f"""{_provenance(est, law, prefix, precision)}
#ifndef {P}_ESTIMATOR_H
#define {P}_ESTIMATOR_H

#include "{prefix}_law.h"

#define {P}_ESTIMATOR_NAME "{est.name}"
#define {P}_ESTIMATOR_LATENCY {est.params.latency} /* L [samples] of the speed source */
#define {P}_ESTIMATOR_SLOTS {slots} /* L + 1 */
#define {P}_ESTIMATOR_GYRO_RATE {_lit(est.sensors.gyro.rate)} /* [Hz] */
#define {P}_ESTIMATOR_SPEED_RATE {_lit(est.sensors.speed_source.rate)} /* [Hz] */
#define {P}_ESTIMATOR_FLAG_UNOBSERVABLE {FLAG_UNOBSERVABLE}
#define {P}_ESTIMATOR_FLAG_INCONSISTENT {FLAG_INCONSISTENT}
#define {P}_ESTIMATOR_FLAG_NONFINITE {FLAG_NONFINITE} /* refused: state unchanged, outputs NaN */

/* The measurements of control sample k = [t_k, t_k+1), complete at t_k+1. */
typedef struct {{
    {prefix}_real encoder_speed[2]; /* rim speeds from the count differences over T_m [m/s] */
    {prefix}_real gyro;             /* the mean of the gyro samples in sample k [rad/s] */
    int gyro_samples;               /* their number; 0: none (gyro is then not read) */
    {prefix}_real speed;            /* the speed source's value of sample k - L [m/s] */
    int speed_valid;                /* 1: speed is a measurement; 0: none (dropout, k < L) */
    int speed_samples;              /* the source's samples in sample k - L (speed their mean) */
}} {prefix}_estimator_measurements;

/* The estimator's state: owned by the caller, fixed size, set by {prefix}_estimator_init. */
typedef struct {{
{state}
}} {prefix}_estimator_state;

/* The prior: nothing observed yet. */
void {prefix}_estimator_init({prefix}_estimator_state *state);

/* One control sample: the estimate (i_r, i_l) [-] of sample k and its half-width [-];
 * returns the flags (bitmask above). */
int {prefix}_estimator_step({prefix}_estimator_state *state,
                            const {prefix}_estimator_measurements *m,
                            {prefix}_real estimate[2], {prefix}_real half_width[2]);

#endif /* {P}_ESTIMATOR_H */
"""


def _consts(pairs) -> str:
    """``static const R`` definitions of ``(name, value, comment)``."""
    return "\n".join(f"static const R {n} = R_({_lit(v)}); /* {why} */" for n, v, why in pairs)


def _common(prefix: str) -> str:
    """The part of both sources that checks the inputs and writes a refusal."""
    P = prefix.upper()
    return f"""typedef {prefix}_estimator_state State;
typedef {prefix}_estimator_measurements Measurements;

/* Whether every input the step reads is finite. */
static int finite_inputs(const Measurements *m)
{{
    if (!(isfinite(m->encoder_speed[0]) && isfinite(m->encoder_speed[1]))) return 0;
    if (m->gyro_samples > 0 && !isfinite(m->gyro)) return 0;
    if (m->speed_samples > 0 && m->speed_valid && !isfinite(m->speed)) return 0;
    return 1;
}}

static int refuse(R estimate[2], R half_width[2])
{{
    estimate[0] = estimate[1] = half_width[0] = half_width[1] = R_(NAN);
    return {P}_ESTIMATOR_FLAG_NONFINITE;
}}"""


def _ekf_source(est: EstimatorData, prefix: str, head: str) -> str:
    p = est.params
    P = prefix.upper()
    walk = p.slip_rate_std**2 * p.sample_time
    var_w = p.encoder_speed_std**2
    consts = _consts(
        [
            ("WHEEL_BASE", p.wheel_base, "b [m]"),
            ("WHEEL_BASE2", p.wheel_base * p.wheel_base, "b^2 [m^2]"),
            ("WALK", walk, "q^2 T_m: the slips' variance growth a sample [-]"),
            ("ENCODER_VAR", var_w, "sigma_w^2 [m^2/s^2]"),
            ("QUARTER_ENCODER_VAR", 0.25 * var_w, "sigma_w^2 / 4 [m^2/s^2]"),
            ("GYRO_VAR", p.gyro_std**2, "sigma_g^2 [rad^2/s^2]"),
            ("SPEED_VAR", p.speed_std**2, "sigma_v^2 [m^2/s^2]"),
            ("LATENCY_WALK", p.latency * walk, "L q^2 T_m [-]"),
            ("GYRO_BIAS", p.gyro_bias, "beta [rad/s]"),
            ("N_SIGMA", p.n_sigma, "the half-width in standard deviations"),
            ("INITIAL_SLIP_R", p.initial_slip[0], "the prior mean [-]"),
            ("INITIAL_SLIP_L", p.initial_slip[1], "the prior mean [-]"),
            ("INITIAL_VAR", p.initial_std**2, "the prior variance of each slip [-]"),
        ]
    )
    return f"""{head}
#include <math.h>

#include "{prefix}_estimator.h"

typedef {prefix}_real R;
#define R_(x) ((R)(x))
#define SLOTS {P}_ESTIMATOR_SLOTS

{consts}

{_common(prefix)}

void {prefix}_estimator_init(State *s)
{{
    int j;
    s->slip[0] = INITIAL_SLIP_R;
    s->slip[1] = INITIAL_SLIP_L;
    s->cov[0][0] = INITIAL_VAR;
    s->cov[0][1] = R_(0);
    s->cov[1][0] = R_(0);
    s->cov[1][1] = INITIAL_VAR;
    for (j = 0; j < SLOTS; ++j) s->history_speed[j][0] = s->history_speed[j][1] = R_(0);
    s->slot = 0;
}}

/* One scalar measurement update in Joseph's form (ekf.py's _update): row H, variance r. */
static void update(R x[2], R P[2][2], const R H[2], R innovation, R r)
{{
    R PH[2], S, K[2], A[2][2], Q[2][2];
    int i, j, k, l;
    PH[0] = P[0][0] * H[0] + P[0][1] * H[1];
    PH[1] = P[1][0] * H[0] + P[1][1] * H[1];
    S = H[0] * PH[0] + H[1] * PH[1] + r;
    K[0] = S > R_(0) ? PH[0] / S : R_(0);
    K[1] = S > R_(0) ? PH[1] / S : R_(0);
    x[0] = x[0] + K[0] * innovation;
    x[1] = x[1] + K[1] * innovation;
    for (i = 0; i < 2; ++i)
        for (j = 0; j < 2; ++j) A[i][j] = (i == j ? R_(1) : R_(0)) - K[i] * H[j];
    for (i = 0; i < 2; ++i) {{
        for (l = 0; l < 2; ++l) {{
            R sum = R_(0);
            for (j = 0; j < 2; ++j)
                for (k = 0; k < 2; ++k) sum += A[i][j] * P[j][k] * A[l][k];
            Q[i][l] = sum + r * K[i] * K[l];
        }}
    }}
    for (i = 0; i < 2; ++i)
        for (l = 0; l < 2; ++l) P[i][l] = R_(0.5) * (Q[i][l] + Q[l][i]);
}}

int {prefix}_estimator_step(State *s, const Measurements *m, R estimate[2], R half_width[2])
{{
    R x[2], P[2][2], H[2], g0, g1, h, r;
    const R *w;
    int slot, i;
    if (!finite_inputs(m)) return refuse(estimate, half_width);
    x[0] = s->slip[0]; /* predict: P + q^2 T_m I */
    x[1] = s->slip[1];
    P[0][0] = s->cov[0][0] + WALK;
    P[0][1] = s->cov[0][1];
    P[1][0] = s->cov[1][0];
    P[1][1] = s->cov[1][1] + WALK;
    slot = s->slot;
    s->history_speed[slot][0] = m->encoder_speed[0];
    s->history_speed[slot][1] = m->encoder_speed[1];
    if (m->gyro_samples > 0) {{ /* gyro: b omega = (1 - i_r) w_r - (1 - i_l) w_l */
        w = m->encoder_speed;
        g0 = R_(1) - x[0];
        g1 = R_(1) - x[1];
        h = (g0 * w[0] - g1 * w[1]) / WHEEL_BASE;
        H[0] = -w[0] / WHEEL_BASE;
        H[1] = w[1] / WHEEL_BASE;
        r = GYRO_VAR / (R)m->gyro_samples + ENCODER_VAR * (g0 * g0 + g1 * g1) / WHEEL_BASE2;
        update(x, P, H, (m->gyro - GYRO_BIAS) - h, r);
    }}
    if (m->speed_samples > 0 && m->speed_valid) {{ /* speed of sample k - L, its w */
        w = s->history_speed[(slot + 1) % SLOTS];
        g0 = R_(1) - x[0];
        g1 = R_(1) - x[1];
        h = R_(0.5) * (g0 * w[0] + g1 * w[1]);
        H[0] = R_(-0.5) * w[0];
        H[1] = R_(-0.5) * w[1];
        r = SPEED_VAR / (R)m->speed_samples + QUARTER_ENCODER_VAR * (g0 * g0 + g1 * g1)
            + LATENCY_WALK * (H[0] * H[0] + H[1] * H[1]);
        update(x, P, H, m->speed - h, r);
    }}
    for (i = 0; i < 2; ++i) {{
        s->slip[i] = x[i];
        s->cov[i][0] = P[i][0];
        s->cov[i][1] = P[i][1];
        estimate[i] = x[i];
        half_width[i] = N_SIGMA * sqrt(P[i][i] > R_(0) ? P[i][i] : R_(0));
    }}
    s->slot = (slot + 1) % SLOTS;
    return 0;
}}
"""


def _interval_source(est: EstimatorData, prefix: str, head: str) -> str:
    p = est.params
    P = prefix.upper()
    grow = p.slip_rate * p.sample_time
    lo, hi = p.slip_range
    consts = _consts(
        [
            ("WHEEL_BASE", p.wheel_base, "b [m]"),
            ("EPS_W", p.encoder_error, "eps_w: the largest encoder speed error [m/s]"),
            ("EPS_G", p.gyro_error, "eps_g: the largest gyro error [rad/s]"),
            ("EPS_V", p.speed_error, "eps_v: the largest speed error [m/s]"),
            ("GROW", grow, "rho T_m: the largest slip change a sample [-]"),
            ("LATE_GROW", grow * p.latency, "rho L T_m [-]"),
            ("SLIP_LO", lo, "the a-priori range of each slip [-]"),
            ("SLIP_HI", hi, "the a-priori range of each slip [-]"),
            ("MARGIN", p.margin, "every bound widened by this against rounding [-]"),
            ("RANK_TOL", p.encoder_error + p.margin, "a singular value below is zero [m/s]"),
        ]
    )
    return f"""{head}
#include <math.h>

#include "{prefix}_estimator.h"

typedef {prefix}_real R;
#define R_(x) ((R)(x))
#define SLOTS {P}_ESTIMATOR_SLOTS
#define LATENCY {P}_ESTIMATOR_LATENCY
#define SWEEPS {p.sweeps}

{consts}

{_common(prefix)}

/* numpy's maximum and minimum (the inputs are finite) */
static R max2(R a, R b)
{{
    return a > b ? a : b;
}}

static R min2(R a, R b)
{{
    return a < b ? a : b;
}}

void {prefix}_estimator_init(State *s)
{{
    int j;
    s->lo[0] = s->lo[1] = SLIP_LO;
    s->hi[0] = s->hi[1] = SLIP_HI;
    s->unobservable = 1;
    s->inconsistent = 0;
    for (j = 0; j < SLOTS; ++j) {{
        s->history_speed[j][0] = s->history_speed[j][1] = R_(0);
        s->history_gyro[j] = R_(0);
        s->history_gyro_samples[j] = 0;
    }}
    s->slot = 0;
}}

/* The interval product [alo, ahi] [blo, bhi] (engine/estimating.py's interval_product). */
static void product(R alo, R ahi, R blo, R bhi, R *lo, R *hi)
{{
    R c0 = alo * blo, c1 = alo * bhi, c2 = ahi * blo, c3 = ahi * bhi;
    *lo = min2(min2(c0, c1), min2(c2, c3));
    *hi = max2(max2(c0, c1), max2(c2, c3));
}}

/* The slip interval after the strips of one sample (interval.py's _contract): the wheels'
 * ground speeds A = (1 - [lo, hi]) W, cut by the gyro's D and the speed's S, and back. */
static void contract(const R lo[2], const R hi[2], const R w_hat[2], R gyro, int gyro_ok,
                     R speed, int speed_ok, R out_lo[2], R out_hi[2])
{{
    R wlo[2], whi[2], alo[2], ahi[2], d_lo, d_hi, s_lo, s_hi, q_lo, q_hi, r_lo, r_hi;
    int c, k, empty = 0;
    for (c = 0; c < 2; ++c) {{
        wlo[c] = w_hat[c] - EPS_W;
        whi[c] = w_hat[c] + EPS_W;
        product(R_(1) - hi[c], R_(1) - lo[c], wlo[c], whi[c], &alo[c], &ahi[c]);
    }}
    d_lo = WHEEL_BASE * (gyro - EPS_G) - MARGIN;
    d_hi = WHEEL_BASE * (gyro + EPS_G) + MARGIN;
    s_lo = R_(2) * (speed - EPS_V) - MARGIN;
    s_hi = R_(2) * (speed + EPS_V) + MARGIN;
    if (gyro_ok && speed_ok) {{ /* both strips: their crossing's bounding box */
        alo[0] = max2(alo[0], R_(0.5) * (s_lo + d_lo));
        ahi[0] = min2(ahi[0], R_(0.5) * (s_hi + d_hi));
        alo[1] = max2(alo[1], R_(0.5) * (s_lo - d_hi));
        ahi[1] = min2(ahi[1], R_(0.5) * (s_hi - d_lo));
    }}
    for (k = 0; k < SWEEPS; ++k) {{
        if (gyro_ok) {{ /* a_r - a_l in D */
            r_lo = max2(alo[0], alo[1] + d_lo);
            r_hi = min2(ahi[0], ahi[1] + d_hi);
            alo[0] = r_lo;
            ahi[0] = r_hi;
            alo[1] = max2(alo[1], alo[0] - d_hi);
            ahi[1] = min2(ahi[1], ahi[0] - d_lo);
        }}
        if (speed_ok) {{ /* a_r + a_l in S */
            alo[0] = max2(alo[0], s_lo - ahi[1]);
            ahi[0] = min2(ahi[0], s_hi - alo[1]);
            alo[1] = max2(alo[1], s_lo - ahi[0]);
            ahi[1] = min2(ahi[1], s_hi - alo[0]);
        }}
    }}
    for (c = 0; c < 2; ++c) {{ /* back to slip, i = 1 - a / w, where W excludes 0 */
        if (alo[c] > ahi[c]) empty = 1;
        if (wlo[c] > R_(0) || whi[c] < R_(0)) {{
            product(alo[c], ahi[c], R_(1) / whi[c], R_(1) / wlo[c], &q_lo, &q_hi);
            out_lo[c] = max2(lo[c], R_(1) - q_hi - MARGIN);
            out_hi[c] = min2(hi[c], R_(1) - q_lo + MARGIN);
        }} else {{
            out_lo[c] = lo[c];
            out_hi[c] = hi[c];
        }}
    }}
    if (empty) {{ /* an empty A: an empty slip interval */
        out_lo[0] = out_lo[1] = R_(INFINITY);
        out_hi[0] = out_hi[1] = R_(-INFINITY);
    }}
}}

/* lo, hi = new_lo, new_hi unless that interval is empty; returns 1 where it was. */
static int unless_empty(R lo[2], R hi[2], const R new_lo[2], const R new_hi[2])
{{
    if (new_lo[0] > new_hi[0] || new_lo[1] > new_hi[1]) return 1;
    lo[0] = new_lo[0];
    lo[1] = new_lo[1];
    hi[0] = new_hi[0];
    hi[1] = new_hi[1];
    return 0;
}}

/* The rank of the sample's rows (sensors.py's slip_rank, a window of the two samples whose
 * rim speeds the gyro and the speed value used), in its closed form. */
static int rank(const R w_now[2], int gyro_row, const R w_then[2], int speed_row)
{{
    R c1[4], c2[4], n1, safe, r12, resid, r22, total, prod, s_max, s_min;
    int j;
    c1[0] = gyro_row ? -(R_(0.5) * w_now[0]) : R_(0);
    c2[0] = gyro_row ? R_(0.5) * w_now[1] : R_(0);
    c1[1] = c2[1] = c1[2] = c2[2] = R_(0);
    c1[3] = speed_row ? -(R_(0.5) * w_then[0]) : R_(0);
    c2[3] = speed_row ? -(R_(0.5) * w_then[1]) : R_(0);
    n1 = R_(0);
    for (j = 0; j < 4; ++j) n1 += c1[j] * c1[j];
    n1 = sqrt(n1);
    safe = n1 > R_(0) ? n1 : R_(1);
    r12 = R_(0);
    for (j = 0; j < 4; ++j) r12 += c1[j] * c2[j];
    r12 = r12 / safe;
    r22 = R_(0);
    for (j = 0; j < 4; ++j) {{
        resid = c2[j] - (r12 / safe) * c1[j];
        r22 += resid * resid;
    }}
    r22 = sqrt(r22);
    total = n1 * n1 + r12 * r12 + r22 * r22;
    prod = n1 * r22;
    s_max = total * total - R_(4) * (prod * prod);
    s_max = sqrt(R_(0.5) * (total + sqrt(s_max > R_(0) ? s_max : R_(0))));
    s_min = prod / (s_max > R_(0) ? s_max : R_(1));
    return (s_max > RANK_TOL) + (s_min > RANK_TOL);
}}

int {prefix}_estimator_step(State *s, const Measurements *m, R estimate[2], R half_width[2])
{{
    R lo[2], hi[2], new_lo[2], new_hi[2], then_lo[2], then_hi[2];
    const R *w_then = m->encoder_speed;
    int c, slot, then, bad, speed_now, speed_then;
    if (!finite_inputs(m)) return refuse(estimate, half_width);
    for (c = 0; c < 2; ++c) {{ /* predict */
        lo[c] = max2(s->lo[c] - GROW, SLIP_LO);
        hi[c] = min2(s->hi[c] + GROW, SLIP_HI);
    }}
    slot = s->slot;
    s->history_speed[slot][0] = m->encoder_speed[0];
    s->history_speed[slot][1] = m->encoder_speed[1];
    s->history_gyro[slot] = m->gyro;
    s->history_gyro_samples[slot] = m->gyro_samples;
    speed_now = m->speed_valid && LATENCY == 0 && m->speed_samples > 0;
    contract(lo, hi, m->encoder_speed, m->gyro, m->gyro_samples > 0, m->speed, speed_now,
             new_lo, new_hi);
    bad = unless_empty(lo, hi, new_lo, new_hi);
    speed_then = m->speed_valid && LATENCY > 0 && m->speed_samples > 0;
    if (speed_then) {{ /* the late speed: the slip of sample k - L, within rho L T_m of ours */
        then = (slot + 1) % SLOTS;
        w_then = s->history_speed[then];
        for (c = 0; c < 2; ++c) {{
            then_lo[c] = max2(lo[c] - LATE_GROW, SLIP_LO);
            then_hi[c] = min2(hi[c] + LATE_GROW, SLIP_HI);
        }}
        contract(then_lo, then_hi, w_then, s->history_gyro[then],
                 s->history_gyro_samples[then] > 0, m->speed, 1, new_lo, new_hi);
        for (c = 0; c < 2; ++c) {{
            new_lo[c] = max2(lo[c], new_lo[c] - LATE_GROW);
            new_hi[c] = min2(hi[c], new_hi[c] + LATE_GROW);
        }}
        bad |= unless_empty(lo, hi, new_lo, new_hi);
    }}
    s->unobservable = rank(m->encoder_speed, m->gyro_samples > 0, w_then,
                           speed_now || speed_then) < 2;
    s->inconsistent = s->inconsistent || bad;
    for (c = 0; c < 2; ++c) {{
        s->lo[c] = lo[c];
        s->hi[c] = hi[c];
        estimate[c] = R_(0.5) * (lo[c] + hi[c]);
        half_width[c] = R_(0.5) * (hi[c] - lo[c]);
    }}
    s->slot = (slot + 1) % SLOTS;
    return (s->unobservable ? {P}_ESTIMATOR_FLAG_UNOBSERVABLE : 0)
           | (s->inconsistent ? {P}_ESTIMATOR_FLAG_INCONSISTENT : 0);
}}
"""


def _vectors_header(v: EstimatorVectors, est: EstimatorData, law: LawData, prefix: str) -> str:
    P = prefix.upper()
    n = len(v.flags)
    phases = ", ".join(f"{name} ({k})" for name, k in PHASES)
    counts = ",\n".join("    {" + ", ".join(str(int(c)) for c in row) + "}" for row in v.counts)
    about = _wrapped(
        f"Test vectors of the {prefix} '{est.name}' estimator: one run of {n} samples, "
        f"{phases}, measured by the estimator's sensors (their dropout raised to "
        f"{MIN_DROPOUT:g}, every value lost in the straight stretch), with the outputs of "
        f"slipbench's numpy estimator; config_sha256 {law.provenance['config_sha256']}."
    )
    return f"""/*
{about}
 */
#ifndef {P}_ESTIMATOR_TEST_VECTORS_H
#define {P}_ESTIMATOR_TEST_VECTORS_H

#define {P}_ESTIMATOR_N_VECTORS {n}
/* encoder_speed r, l [m/s], gyro [rad/s], speed [m/s] */
static const double {P}_ETV_IN[{n}][4] = {{
{_rows(v.inputs)}
}};
/* gyro_samples, speed_valid, speed_samples */
static const int {P}_ETV_COUNTS[{n}][3] = {{
{counts}
}};
static const double {P}_ETV_ESTIMATE[{n}][2] = {{
{_rows(v.estimate)}
}};
static const double {P}_ETV_HALF_WIDTH[{n}][2] = {{
{_rows(v.half_width)}
}};
static const int {P}_ETV_FLAGS[{n}] = {{{", ".join(str(int(f)) for f in v.flags)}}};
#endif
"""


def _test_program(prefix: str) -> str:
    P = prefix.upper()
    return f"""/* Checks the {prefix} estimator against the numpy estimator's vectors; exit 0 if
 * they agree and a non-finite input is refused. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "{prefix}_estimator.h"
#include "{prefix}_estimator_test_vectors.h"

static double rel(double a, double b)
{{
    return fabs(a - b) / (1.0 + fabs(b));
}}

int main(void)
{{
    const int is_double = sizeof({prefix}_real) == sizeof(double);
    const double tol = is_double ? 1e-12 : {FLOAT_TOLERANCE:.0e};
    {prefix}_estimator_state state, before;
    {prefix}_estimator_measurements m;
    {prefix}_real estimate[2], half_width[2];
    double d_est = 0.0, d_half = 0.0, r;
    int i, c, flags, flag_mismatch = 0, refused;
    {prefix}_estimator_init(&state);
    for (i = 0; i < {P}_ESTIMATOR_N_VECTORS; ++i) {{
        m.encoder_speed[0] = ({prefix}_real){P}_ETV_IN[i][0];
        m.encoder_speed[1] = ({prefix}_real){P}_ETV_IN[i][1];
        m.gyro = ({prefix}_real){P}_ETV_IN[i][2];
        m.speed = ({prefix}_real){P}_ETV_IN[i][3];
        m.gyro_samples = {P}_ETV_COUNTS[i][0];
        m.speed_valid = {P}_ETV_COUNTS[i][1];
        m.speed_samples = {P}_ETV_COUNTS[i][2];
        flags = {prefix}_estimator_step(&state, &m, estimate, half_width);
        if (flags != {P}_ETV_FLAGS[i]) {{
            if (flag_mismatch < 5)
                printf("vector %d: flags %d, expected %d\\n", i, flags, {P}_ETV_FLAGS[i]);
            ++flag_mismatch;
        }}
        for (c = 0; c < 2; ++c) {{
            r = rel((double)estimate[c], {P}_ETV_ESTIMATE[i][c]);
            if (!(r <= d_est)) d_est = r;
            r = rel((double)half_width[c], {P}_ETV_HALF_WIDTH[i][c]);
            if (!(r <= d_half)) d_half = r;
        }}
    }}
    /* a non-finite input is refused: the state is left as it was, the outputs are NaN */
    memcpy(&before, &state, sizeof state);
    m.gyro = ({prefix}_real)NAN;
    m.gyro_samples = 1;
    flags = {prefix}_estimator_step(&state, &m, estimate, half_width);
    refused = flags == {P}_ESTIMATOR_FLAG_NONFINITE && memcmp(&before, &state, sizeof state) == 0
              && isnan(estimate[0]) && isnan(estimate[1]) && isnan(half_width[0])
              && isnan(half_width[1]);
    printf("%d estimator vectors (%s, %s): max |d estimate| = %.3g, max |d half-width| = %.3g "
           "(relative to 1 + |value|), flag mismatches %d, non-finite input refused: %s, "
           "tolerance %.0e\\n", {P}_ESTIMATOR_N_VECTORS, {P}_ESTIMATOR_NAME,
           is_double ? "double" : "float", d_est, d_half, flag_mismatch, refused ? "yes" : "no",
           tol);
    return (d_est <= tol && d_half <= tol && flag_mismatch == 0 && refused) ? 0 : 1;
}}
"""


def estimator_files(
    est: EstimatorData, law: LawData, prefix: str, precision: str
) -> dict[str, str]:
    """The estimator's C files by name: header, source, test vectors (from the numpy
    estimator, :func:`~.estimator_vectors.make_estimator_vectors`) and test program."""
    est.check_law(law.sample_time, law.wheel_base)
    head = _provenance(est, law, prefix, precision)
    source = _ekf_source if est.name == "ekf" else _interval_source
    vectors = make_estimator_vectors(est, law.v_ref_bounds, law.slip_bounds)
    return {
        f"{prefix}_estimator.h": _header(est, law, prefix, precision),
        f"{prefix}_estimator.c": source(est, prefix, head),
        f"{prefix}_estimator_test_vectors.h": _vectors_header(vectors, est, law, prefix),
        f"{prefix}_estimator_test.c": _test_program(prefix),
    }


def write_estimator_c(
    est: EstimatorData, law: LawData, out: Path, *, prefix: str, precision: str
) -> list[Path]:
    """Write the estimator's C files into ``out`` (beside the law's); returns the paths."""
    files = estimator_files(est, law, prefix, precision)
    return [write_text(Path(out) / name, text) for name, text in files.items()]
