"""C99 export of a certified law: header, source, test vectors, test program, Makefile, CMake.

The generated code allocates nothing, has no mutable globals, includes only ``<math.h>`` (the
test program also ``<stdio.h>``), and keeps every number in ``static const`` tables.  It computes
exactly what :class:`slipbench.design.law.Law` computes, in the same order of operations, so the
double build matches the Python law to round-off; the shipped test vectors (the Python law's
outputs) check that on the target.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from slipbench.design.law import FLAG_CLAMPED, FLAG_NONFINITE, FLAG_SATURATED
from slipbench.errors import UsageError
from slipbench.export.lawdata import LawData, slip_error_lines
from slipbench.io import write_text

__all__ = ["PRECISIONS", "check_precision", "check_prefix", "make_test_vectors", "write_c"]

PRECISIONS = ("double", "float")
_N_INSIDE, _N_OUTSIDE, _N_NONFINITE = 700, 400, 100
VECTOR_SEED = 20_261_214

# ----------------------------------------------------------------------------- naming rules

_C_KEYWORDS = frozenset(
    {
        "auto",
        "break",
        "case",
        "char",
        "const",
        "continue",
        "default",
        "do",
        "double",
        "else",
        "enum",
        "extern",
        "float",
        "for",
        "goto",
        "if",
        "inline",
        "int",
        "long",
        "register",
        "restrict",
        "return",
        "short",
        "signed",
        "sizeof",
        "static",
        "struct",
        "switch",
        "typedef",
        "union",
        "unsigned",
        "void",
        "volatile",
        "while",
        "_Bool",
        "_Complex",
        "_Imaginary",
    }
)


def check_prefix(prefix: str) -> str:
    """``prefix`` if it is a C identifier that is not a keyword (<= 31 characters).

    Raises
    ------
    UsageError
        Naming what is wrong with it.
    """
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,30}", prefix) or prefix in _C_KEYWORDS:
        msg = (
            f"--prefix {prefix!r}: expected a C identifier (a letter or _, then letters, digits "
            "or _, at most 31 characters, not a C keyword)"
        )
        raise UsageError(msg)
    return prefix


def check_precision(precision: str) -> str:
    """``precision`` if it is a C real type of :data:`PRECISIONS`.

    Raises
    ------
    UsageError
        Naming the allowed ones.
    """
    if precision not in PRECISIONS:
        msg = f"--precision {precision!r}: expected one of {', '.join(PRECISIONS)}"
        raise UsageError(msg)
    return precision


# ----------------------------------------------------------------------------- the files


def _lit(x: float) -> str:
    """A C literal of ``x`` that round-trips (NaN and infinities by the math.h macros)."""
    if np.isnan(x):
        return "NAN"
    if np.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    text = repr(float(x))
    return text if any(c in text for c in ".en") else text + ".0"


def _rows(a: np.ndarray) -> str:
    return ",\n".join("    {" + ", ".join(_lit(v) for v in row) + "}" for row in np.atleast_2d(a))


def make_test_vectors(data: LawData, seed: int = VECTOR_SEED):
    """Inputs (n, 7) = (e_x, e_y, e_theta, v_r_ref, v_l_ref, i_r, i_l) inside Gamma, outside it
    and with non-finite entries, and the Python law's wheels (n, 2), flags (n,), K(gamma) (n, 6)
    and gain flags (n,).

    Points within 1e-3 of a clamping or saturation boundary are left out, so that a float build
    takes the same branches as the double reference.
    """
    rng = np.random.default_rng(seed)
    law = data.law()
    lo, hi = data.vertices[0], data.vertices[-1]
    width = hi - lo
    e_scale = np.array([0.3, 0.3, 0.2])

    def draw(n: int, outside: bool) -> np.ndarray:
        g = rng.uniform(lo + 0.01 * width, hi - 0.01 * width, (n, 4))
        if outside:  # one or two coordinates well outside the box
            for row in g:
                for k in rng.choice(4, size=rng.integers(1, 3), replace=False):
                    side = rng.choice([-1.0, 1.0])
                    row[k] = (hi[k] if side > 0 else lo[k]) + side * rng.uniform(0.05, 0.5) * max(
                        width[k], 0.1
                    )
            g[:, 2:] = np.minimum(g[:, 2:], 0.95)  # a slip estimate stays below one
        e = rng.normal(0.0, 1.0, (n, 3)) * e_scale * rng.choice([0.1, 1.0, 5.0], (n, 1))
        return np.concatenate([e, g], axis=1)

    def usable(x: np.ndarray) -> np.ndarray:
        g = x[:, 3:]
        near_box = np.any(np.minimum(np.abs(g - lo), np.abs(g - hi)) < 1e-3, axis=1)
        gc = np.clip(g, lo, hi)
        w = law.gain(gc)
        u = np.einsum("nij,nj->ni", w, x[:, :3])
        from slipbench.design.model import wheel_speeds

        raw = wheel_speeds(u, g[:, :2], gc[:, 2:], data.wheel_base)
        near_sat = np.any(
            (np.abs(raw) < 1e-3) | (np.abs(raw - data.max_wheel_speed) < 1e-3), axis=1
        )
        return ~(near_box | near_sat)

    parts = []
    for n, outside in ((_N_INSIDE, False), (_N_OUTSIDE, True)):
        x = draw(3 * n, outside)
        parts.append(x[usable(x)][:n])
    bad = draw(_N_NONFINITE, False)
    where = rng.integers(0, 7, _N_NONFINITE)
    bad[np.arange(_N_NONFINITE), where] = rng.choice([np.nan, np.inf, -np.inf], _N_NONFINITE)
    parts.append(bad)
    inputs = np.concatenate(parts)
    wheels, flags = law.with_flags(inputs[:, :3], inputs[:, 3:5], inputs[:, 5:7])
    finite = np.isfinite(inputs[:, 3:]).all(axis=1)
    gamma = np.where(finite[:, None], inputs[:, 3:], 0.0)
    K = law.gain(gamma).reshape(-1, 6)
    K[~finite] = 0.0
    clamped = np.any(np.clip(gamma, lo, hi) != gamma, axis=1)
    gain_flags = np.where(finite, np.where(clamped, FLAG_CLAMPED, 0), FLAG_NONFINITE)
    return inputs, wheels, flags, K, gain_flags


def _provenance(data: LawData, precision: str) -> str:
    p = data.provenance
    c = p["certificate"]
    slip = "\n".join(f" * {line}" for line in slip_error_lines(p))
    return f"""/*
 * slipbench certified law (42)-(44), exported as C99 ({precision}).
 *
 * Provenance: config '{p["config_name"]}', config_sha256 {p["config_sha256"]},
 *   data_sha256 {p["data_sha256"]},
 *   mu = {p["mu"]:.9g} (certified cost bound), model {p["model"]}, formulation {p["formulation"]},
 *   solver {p["solver"]} (status {p["status"]}), slipbench {p["slipbench_version"]},
 *   created {p["created_utc"]}.
 * Certificate (slipbench's numpy check; passed = {str(c["passed"]).lower()}):
 *   Lyapunov residual at the vertices {c["lyapunov_vertex_max_eig"]:.3e}, inside Gamma
 *   {c["lyapunov_interior_max_eig"]:.3e} (relative, <= 1e-6), spectral radius
 *   {c["spectral_radius_max"]:.6f}, input margin {c["input_margin_min"]:.4g} m/s, state margin
 *   {c["state_margin_min"]:.4g}, max psi'P psi {c["performance_max_level"]:.6f}.
{slip}
 *
 * Units: m, s, rad, m/s; slips are dimensionless.  Arrays: e = (e_x, e_y, e_theta), the
 * tracking error in the robot frame, eq. (6); v_ref = (v_r_ref, v_l_ref) and
 * slip_est = (i_r, i_l), right wheel first; gamma = (v_r_ref, v_l_ref, i_r, i_l);
 * K is 2x3 row-major (u = K e, u = (u_1 [m/s], u_2 [rad/s])).
 * Certified is the law inside Gamma without saturation; outside, gamma is clamped into Gamma
 * for the weights (flag 1) and the wheel commands are saturated to [0, v^M] (flag 2).
 */"""


def _header(data: LawData, prefix: str, precision: str) -> str:
    P = prefix.upper()
    v_lo, v_hi = data.v_ref_bounds
    s_lo, s_hi = data.slip_bounds
    return f"""{_provenance(data, precision)}
#ifndef {P}_LAW_H
#define {P}_LAW_H

typedef {precision} {prefix}_real;

#define {P}_SAMPLE_TIME {_lit(data.sample_time)} /* T_m [s] */
#define {P}_WHEEL_BASE {_lit(data.wheel_base)} /* b [m] */
#define {P}_MAX_WHEEL_SPEED {_lit(data.max_wheel_speed)} /* v^M [m/s] */
#define {P}_V_REF_LO {_lit(v_lo)} /* Gamma: reference wheel speeds [m/s] */
#define {P}_V_REF_HI {_lit(v_hi)}
#define {P}_SLIP_LO {_lit(s_lo)} /* Gamma: slips [-] */
#define {P}_SLIP_HI {_lit(s_hi)}
#define {P}_FLAG_CLAMPED {FLAG_CLAMPED} /* gamma was outside Gamma and clamped for the weights */
#define {P}_FLAG_SATURATED {FLAG_SATURATED} /* a wheel command was saturated to [0, v^M] */
#define {P}_FLAG_NONFINITE {FLAG_NONFINITE} /* a non-finite input: both wheel speeds are 0 */

/* Wheel speeds [m/s] for one sample; returns the flags (bitmask above). */
int {prefix}_wheels(const {prefix}_real e[3], const {prefix}_real v_ref[2],
                    const {prefix}_real slip_est[2], {prefix}_real wheels[2]);

/* K(gamma) = sum_j lambda_j(gamma) K_j, gamma clamped into Gamma; K row-major 2x3.
 * Returns {FLAG_CLAMPED} if gamma was clamped, {FLAG_NONFINITE} (and K = 0) if it is not finite. */
int {prefix}_gain(const {prefix}_real gamma[4], {prefix}_real K[6]);

#endif /* {P}_LAW_H */
"""


def _source(data: LawData, prefix: str, precision: str) -> str:
    P = prefix.upper()
    lo, hi = data.vertices[0], data.vertices[-1]
    flat = data.gains.reshape(16, 6)
    return f"""{_provenance(data, precision)}
#include <math.h>

#include "{prefix}_law.h"

typedef {prefix}_real R;
#define R_(x) ((R)(x))

static const R GAMMA_LO[4] = {{{", ".join(_lit(v) for v in lo)}}};
static const R GAMMA_HI[4] = {{{", ".join(_lit(v) for v in hi)}}};
/* vertex gains K_j, row-major 2x3 each; vertex j has bit (3 - k) set when gamma_k is at its
 * upper bound (k = 0..3 for v_r_ref, v_l_ref, i_r, i_l) */
static const R GAINS[16][6] = {{
{_rows(flat)}
}};

/* Clamp gamma into Gamma and compute its multilinear weights; returns 1 if it was clamped. */
static int weights(const R gamma[4], R clamped[4], R w[16])
{{
    int k, i, n = 2, was_clamped = 0;
    R t[4];
    for (k = 0; k < 4; ++k) {{
        R g = gamma[k], width = GAMMA_HI[k] - GAMMA_LO[k];
        if (g < GAMMA_LO[k]) {{
            g = GAMMA_LO[k];
            was_clamped = 1;
        }} else if (g > GAMMA_HI[k]) {{
            g = GAMMA_HI[k];
            was_clamped = 1;
        }}
        clamped[k] = g;
        t[k] = width > R_(0) ? (g - GAMMA_LO[k]) / width : R_(0);
        if (t[k] < R_(0)) t[k] = R_(0);
        if (t[k] > R_(1)) t[k] = R_(1);
    }}
    w[0] = R_(1) - t[0];
    w[1] = t[0];
    for (k = 1; k < 4; ++k) {{
        for (i = n - 1; i >= 0; --i) {{
            w[2 * i + 1] = w[i] * t[k];
            w[2 * i] = w[i] * (R_(1) - t[k]);
        }}
        n *= 2;
    }}
    return was_clamped;
}}

static R saturate(R v, int *flags)
{{
    if (v < R_(0)) {{
        *flags |= {P}_FLAG_SATURATED;
        return R_(0);
    }}
    if (v > R_({P}_MAX_WHEEL_SPEED)) {{
        *flags |= {P}_FLAG_SATURATED;
        return R_({P}_MAX_WHEEL_SPEED);
    }}
    return v;
}}

static void blend(const R w[16], R K[6])
{{
    int j, c;
    for (c = 0; c < 6; ++c) {{
        R s = R_(0);
        for (j = 0; j < 16; ++j) s += w[j] * GAINS[j][c];
        K[c] = s;
    }}
}}

int {prefix}_gain(const R gamma[4], R K[6])
{{
    R clamped[4], w[16];
    int c;
    if (!(isfinite(gamma[0]) && isfinite(gamma[1]) && isfinite(gamma[2]) && isfinite(gamma[3]))) {{
        for (c = 0; c < 6; ++c) K[c] = R_(0);
        return {P}_FLAG_NONFINITE;
    }}
    c = weights(gamma, clamped, w) ? {P}_FLAG_CLAMPED : 0;
    blend(w, K);
    return c;
}}

int {prefix}_wheels(const R e[3], const R v_ref[2], const R slip_est[2], R wheels[2])
{{
    R gamma[4], clamped[4], w[16], K[6], u0, u1, half, v_r, v_l;
    int flags;
    if (!(isfinite(e[0]) && isfinite(e[1]) && isfinite(e[2]) && isfinite(v_ref[0])
          && isfinite(v_ref[1]) && isfinite(slip_est[0]) && isfinite(slip_est[1]))) {{
        wheels[0] = R_(0);
        wheels[1] = R_(0);
        return {P}_FLAG_NONFINITE;
    }}
    gamma[0] = v_ref[0];
    gamma[1] = v_ref[1];
    gamma[2] = slip_est[0];
    gamma[3] = slip_est[1];
    flags = weights(gamma, clamped, w) ? {P}_FLAG_CLAMPED : 0;
    blend(w, K);
    u0 = K[0] * e[0] + K[1] * e[1] + K[2] * e[2]; /* (44) */
    u1 = K[3] * e[0] + K[4] * e[1] + K[5] * e[2];
    half = R_(0.5) * R_({P}_WHEEL_BASE) * u1; /* (15)(16), the raw v_ref, the clamped slip */
    v_r = (v_ref[0] - u0 - half) / (R_(1) - clamped[2]);
    v_l = (-v_ref[1] + u0 - half) / (R_(-1) + clamped[3]);
    wheels[0] = saturate(v_r, &flags);
    wheels[1] = saturate(v_l, &flags);
    return flags;
}}
"""


def _vectors_header(data: LawData, prefix: str) -> str:
    P = prefix.upper()
    x, wheels, flags, K, gflags = make_test_vectors(data)
    n = len(x)
    return f"""/* Test vectors of the {prefix} law: inputs
 * (e_x, e_y, e_theta, v_r_ref, v_l_ref, i_r, i_l) inside Gamma, outside it and non-finite,
 * with the outputs of slipbench's Python law (gains.law());
 * config_sha256 {data.provenance["config_sha256"]}. */
#ifndef {P}_TEST_VECTORS_H
#define {P}_TEST_VECTORS_H
#include <math.h>

#define {P}_N_VECTORS {n}
static const double {P}_TV_IN[{n}][7] = {{
{_rows(x)}
}};
static const double {P}_TV_WHEELS[{n}][2] = {{
{_rows(wheels)}
}};
static const int {P}_TV_FLAGS[{n}] = {{{", ".join(str(int(f)) for f in flags)}}};
static const double {P}_TV_K[{n}][6] = {{
{_rows(K)}
}};
static const int {P}_TV_GAIN_FLAGS[{n}] = {{{", ".join(str(int(f)) for f in gflags)}}};
#endif
"""


def _test_program(prefix: str) -> str:
    P = prefix.upper()
    return f"""/* Checks the {prefix} law against the Python law's vectors; exit 0 if all agree. */
#include <math.h>
#include <stdio.h>

#include "{prefix}_law.h"
#include "{prefix}_test_vectors.h"

/* |a - b| relative to 1 + |b|: a float law is accurate relative to its numbers (the gains of
 * a robot 1 mm wide are ~1e3), a double one to round-off */
static double rel(double a, double b)
{{
    return fabs(a - b) / (1.0 + fabs(b));
}}

int main(void)
{{
    const double tol = sizeof({prefix}_real) == sizeof(double) ? 1e-12 : 1e-4;
    double max_dw = 0.0, max_dk = 0.0, rel_dw = 0.0, rel_dk = 0.0;
    int i, c, flag_mismatch = 0;
    for (i = 0; i < {P}_N_VECTORS; ++i) {{
        {prefix}_real e[3], v_ref[2], slip[2], gamma[4], wheels[2], K[6];
        int flags, gflags;
        for (c = 0; c < 3; ++c) e[c] = ({prefix}_real){P}_TV_IN[i][c];
        for (c = 0; c < 2; ++c) v_ref[c] = ({prefix}_real){P}_TV_IN[i][3 + c];
        for (c = 0; c < 2; ++c) slip[c] = ({prefix}_real){P}_TV_IN[i][5 + c];
        for (c = 0; c < 4; ++c) gamma[c] = ({prefix}_real){P}_TV_IN[i][3 + c];
        flags = {prefix}_wheels(e, v_ref, slip, wheels);
        gflags = {prefix}_gain(gamma, K);
        if (flags != {P}_TV_FLAGS[i] || gflags != {P}_TV_GAIN_FLAGS[i]) {{
            if (flag_mismatch < 5)
                printf("vector %d: flags %d/%d, expected %d/%d\\n", i, flags, gflags,
                       {P}_TV_FLAGS[i], {P}_TV_GAIN_FLAGS[i]);
            ++flag_mismatch;
        }}
        for (c = 0; c < 2; ++c) {{
            double d = fabs((double)wheels[c] - {P}_TV_WHEELS[i][c]);
            double r = rel((double)wheels[c], {P}_TV_WHEELS[i][c]);
            if (!(d <= max_dw)) max_dw = d;
            if (!(r <= rel_dw)) rel_dw = r;
        }}
        for (c = 0; c < 6; ++c) {{
            double d = fabs((double)K[c] - {P}_TV_K[i][c]);
            double r = rel((double)K[c], {P}_TV_K[i][c]);
            if (!(d <= max_dk)) max_dk = d;
            if (!(r <= rel_dk)) rel_dk = r;
        }}
    }}
    printf("%d vectors (%s): max |dwheels| = %.3g m/s, max |dK| = %.3g (relative to 1 + |value|: "
           "%.3g, %.3g), flag mismatches %d, tolerance %.0e\\n", {P}_N_VECTORS,
           sizeof({prefix}_real) == sizeof(double) ? "double" : "float", max_dw, max_dk,
           rel_dw, rel_dk, flag_mismatch, tol);
    return (rel_dw <= tol && rel_dk <= tol && flag_mismatch == 0) ? 0 : 1;
}}
"""


def _makefile(prefix: str, estimator: bool = False) -> str:
    """The Makefile of the law, and of the estimator beside it when ``estimator``."""
    e = f"{prefix}_estimator"
    what = (
        f"""# Builds lib{prefix}.a and the test programs; `make test` checks the law against the
# Python law's vectors and the estimator against the numpy estimator's, `make sanitize`
# runs the same checks under ASan and UBSan."""
        if estimator
        else f"""# Builds lib{prefix}.a and the test program; `make test` checks the law against the
# Python law's vectors, `make sanitize` runs the same check under ASan and UBSan."""
    )
    programs = f"{prefix}_test" + (f" {e}_test" if estimator else "")
    objects = f"{prefix}_law.o" + (f" {e}.o" if estimator else "")
    san = f"{prefix}_test_san" + (f" {e}_test_san" if estimator else "")
    est_rules = (
        f"""
{e}.o: {e}.c {e}.h {prefix}_law.h
\t$(CC) $(CFLAGS) -c -o $@ {e}.c
"""
        if estimator
        else ""
    )
    est_test = (
        f"""
{e}_test: {e}_test.c {e}_test_vectors.h {e}.h {prefix}_law.h lib{prefix}.a
\t$(CC) $(CFLAGS) -o $@ {e}_test.c lib{prefix}.a -lm
"""
        if estimator
        else ""
    )
    est_san = (
        f"""
{e}_test_san: {e}.c {e}.h {prefix}_law.h {e}_test.c {e}_test_vectors.h
\t$(CC) $(SANFLAGS) -o $@ {e}.c {e}_test.c -lm
"""
        if estimator
        else ""
    )
    runs = "".join(f"\t./{name}\n" for name in programs.split())
    san_runs = "".join(f"\t./{name}\n" for name in san.split())
    est_clean = f" {e}.o {e}_test {e}_test_san" if estimator else ""
    return f"""{what}
CC ?= cc
CFLAGS ?= -std=c99 -pedantic -Wall -Wextra -Werror -O2
SANFLAGS = -std=c99 -pedantic -Wall -Wextra -Werror -O1 -g -fno-omit-frame-pointer \\
\t-fsanitize=address,undefined -fno-sanitize-recover=all

all: lib{prefix}.a {programs}

{prefix}_law.o: {prefix}_law.c {prefix}_law.h
\t$(CC) $(CFLAGS) -c -o $@ {prefix}_law.c
{est_rules}
lib{prefix}.a: {objects}
\tar rcs $@ $^

{prefix}_test: {prefix}_test.c {prefix}_test_vectors.h lib{prefix}.a
\t$(CC) $(CFLAGS) -o $@ {prefix}_test.c lib{prefix}.a -lm
{est_test}
test: {programs}
{runs}
{prefix}_test_san: {prefix}_law.c {prefix}_law.h {prefix}_test.c {prefix}_test_vectors.h
\t$(CC) $(SANFLAGS) -o $@ {prefix}_law.c {prefix}_test.c -lm
{est_san}
# AddressSanitizer maps its shadow memory (~16 TiB of address space on x86-64) at start: under
# a limit on virtual memory it cannot, and says "failed to allocate"; said here in one line.
sanitize: {san}
\t@limit=$$(ulimit -v 2>/dev/null || echo unlimited); if [ "$$limit" != unlimited ]; then \\
\t  echo "make sanitize: AddressSanitizer needs unlimited virtual memory for its shadow" \\
\t    "memory, but ulimit -v is $$limit KiB (run: ulimit -v unlimited; make sanitize)" >&2; \\
\t  exit 2; fi
{san_runs}
clean:
\trm -f {prefix}_law.o lib{prefix}.a {prefix}_test {prefix}_test_san{est_clean}

.PHONY: all test sanitize clean
"""


def _cmake(prefix: str, estimator: bool = False) -> str:
    """The CMakeLists.txt of the law, and of the estimator beside it when ``estimator``."""
    e = f"{prefix}_estimator"
    sources = f"{prefix}_law.c" + (f" {e}.c" if estimator else "")
    est_test = (
        f"""add_executable({e}_test {e}_test.c)
target_link_libraries({e}_test PRIVATE {prefix})
"""
        if estimator
        else ""
    )
    est_ctest = f"add_test(NAME {e}_vectors COMMAND {e}_test)\n" if estimator else ""
    return f"""cmake_minimum_required(VERSION 3.10)
project({prefix}_law C)
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
add_library({prefix} STATIC {sources})
target_include_directories({prefix} PUBLIC ${{CMAKE_CURRENT_SOURCE_DIR}})
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options({prefix} PRIVATE -pedantic -Wall -Wextra -Werror)
endif()
find_library(M_LIBRARY m)
if(M_LIBRARY)
  target_link_libraries({prefix} PUBLIC ${{M_LIBRARY}})
endif()
add_executable({prefix}_test {prefix}_test.c)
target_link_libraries({prefix}_test PRIVATE {prefix})
{est_test}enable_testing()
add_test(NAME {prefix}_vectors COMMAND {prefix}_test)
{est_ctest}"""


def write_c(
    data: LawData, out: Path, *, prefix: str, precision: str, estimator: bool = False
) -> list[Path]:
    """Write the C export into ``out``; returns the paths.  With ``estimator``, the Makefile
    and CMakeLists.txt also build and test the estimator's files
    (:mod:`slipbench.export.estimator_c` writes them)."""
    check_prefix(prefix)
    check_precision(precision)
    out = Path(out)
    files = {
        f"{prefix}_law.h": _header(data, prefix, precision),
        f"{prefix}_law.c": _source(data, prefix, precision),
        f"{prefix}_test_vectors.h": _vectors_header(data, prefix),
        f"{prefix}_test.c": _test_program(prefix),
        "Makefile": _makefile(prefix, estimator),
        "CMakeLists.txt": _cmake(prefix, estimator),
    }
    return [write_text(out / name, text) for name, text in files.items()]
