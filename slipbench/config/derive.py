"""A starting design for a robot with no preset, derived from its own numbers.

``slipbench init --wheel-base B --max-wheel-speed V --sample-time T [--max-slip I]`` needs a
whole config from four numbers: the reference speed range, the design box Gamma, the state box
(37), the performance region Psi (39), the weights Q and R, a trajectory inside Gamma and a
closed loop.  :func:`derive_design` is that derivation -- plain arithmetic on the four numbers,
no I/O and no solve -- and :class:`Rules` holds its constants, each with its reason (the user
guide's docs/guide/robot.md repeats them).  Whether the result certifies is decided by a solve
(``slipbench.api.init_config``), never assumed.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from slipbench.errors import UsageError

__all__ = [
    "DEFAULT_MAX_SLIP",
    "DEFAULT_NAME",
    "NUMBER_BOUNDS",
    "RULES",
    "Derived",
    "Rules",
    "check_numbers",
    "derive_design",
    "rules_with",
]

#: ``--max-slip`` when it is not given: the paper's largest slip is 0.3 on sand; 0.2 is a
#: robot on ordinary floors and grass (the warehouse preset's).
DEFAULT_MAX_SLIP = 0.2
#: ``--name`` when it is not given.
DEFAULT_NAME = "my_robot"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class Rules:
    """The constants of the derivation (see :func:`derive_design` for how each is used).

    Attributes
    ----------
    headroom : float
        eta_bar = v^M - v_ref^M / (1 - i^M) as a fraction of v^M [-]: the share of the wheel
        speed left to the feedback under the largest slip (the presets: 7--36 %; the input
        bound (35) gives the feedback at most eta_bar per wheel).
    turn_per_sample : float
        Largest rotation the model may make in one sample, T_m alpha_max [rad]: A_gamma = I +
        T_m F_gamma is the Euler step of a rotation; above ~0.25 rad it is no longer a good one,
        and every vertex's open loop grows by sqrt(1 + (T_m alpha)^2) per sample (the paper:
        0.24 rad).
    turn_rate : float
        Largest turn rate of the design box, alpha_max = (v_ref^M - v_ref^lo (1 - i^M)) / b
        [rad/s] (the presets: 0.5--2.9).  A box that turns faster asks one Lyapunov function to
        hold while the error frame spins; measured: without this cap, 5 small fast robots of
        the zoo (b <= 0.2 m, v^M >= 2 m/s, T_m >= 5 ms) are infeasible, with it all certify.
    lo_fraction : float
        v_ref^lo / v_ref^M [-]: the slowest reference the design covers.  Lateral error is
        corrected through the heading at the reference speed (d e_y / dt = v e_theta - alpha
        e_x), so the design needs a floor above zero; and the narrower the range, the smaller
        the box's turn rate alpha_max.  Measured on the zoo of ``tests/design/test_zoo.py``:
        with 0.25 (the presets' 0.2--0.4), 2 of its 100 robots end ``optimal_inaccurate`` on
        every rung (b = 0.1 m, v^M = 4 m/s, T_m = 0.1 s; b = 0.8 m, v^M = 0.2 m/s, T_m = 5 ms),
        with 0.5 all certify.
    settle_time : float
        Psi's position half-width = settle_time v_ref^lo [s]: what the slowest reference
        covers in this time (the presets: 0.5--1 s).
    box_ratio : float
        error_max / Psi for the positions [-]: room for the invariant ellipsoid between Psi and
        the state box (the presets: 3--6).
    psi_heading, max_heading : float
        Psi's heading half-width and the state box's heading bound [rad] (the presets: 0.1--0.17
        and 0.4--0.52; the linear model of (7) holds for small angles).
    omega_max : float
        Largest turn rate of the trajectory [rad/s] (the presets: 0.3--0.8).
    trajectory_fill : float
        Share of the design range the trajectory's wheel speeds use [-] (margin inside Gamma).
    duration, period : float
        The slalom's length and the period of its omega_ref [s] (the presets': 20 s, 10 s).
    min_samples : int
        Fewest samples per period of omega_ref: T_m <= period / min_samples, else ``init``
        refuses the sample time (the slalom would not be a slalom at that rate).
    """

    headroom: float = 0.4
    turn_per_sample: float = 0.25
    turn_rate: float = 3.0
    lo_fraction: float = 0.5
    settle_time: float = 0.75
    box_ratio: float = 4.0
    psi_heading: float = 0.15
    max_heading: float = 0.5
    omega_max: float = 0.8
    trajectory_fill: float = 0.8
    duration: float = 20.0
    period: float = 10.0
    min_samples: int = 20


RULES = Rules()


@dataclass(frozen=True)
class Derived:
    """A derived design: the config mapping and what limited it.

    Attributes
    ----------
    data : dict
        The raw config mapping (what ``parse_config`` validates).
    limited_by : {"headroom", "turn per sample", "turn rate"}
        Which rule set v_ref^M (see :func:`derive_design`, rule 2).
    eta_bar : float
        v^M - v_ref^M / (1 - i^M) of the derived design [m/s].
    numbers : str
        The robot's numbers in words (for the config's header).
    notes : str
        How the design was derived from them, in one paragraph (for the config's header).
    """

    data: dict[str, Any]
    limited_by: str
    eta_bar: float
    numbers: str
    notes: str


def _sig(x: float, digits: int = 3, how: str = "nearest") -> float:
    """``x`` rounded to ``digits`` significant digits (``down``/``up``: toward 0/infinity)."""
    if x == 0:
        return 0.0
    scale = 10 ** (digits - 1 - math.floor(math.log10(abs(x))))
    op = {"nearest": round, "down": math.floor, "up": math.ceil}[how]
    return float(op(x * scale) / scale)


#: The range of each of ``init``'s numbers: option -> (lowest, highest, unit).  Upper ends: a
#: robot 100 m wide or with wheels at 100 m/s is none ``init`` is for, and these keep every
#: derived design inside the design's own bounds (lengths, speeds, times <= 10^6, Q and R
#: entries <= 10^12, :mod:`slipbench.design.spec`: R = diag(1/eta^2, (b/2)^2/eta^2) grows as
#: (b/v^M)^2, so b and v^M must not be 10^6 apart); the sample time's is the trajectory's
#: (``Rules.period / Rules.min_samples``, 0.5 s with :data:`RULES`).  Lower ends: 1 mm,
#: 1 mm/s, 0.1 ms (a 10 kHz loop); the slip's range is [0, 0.99] (1 % of the traction left;
#: at 0.999999 the derived Q passes 10^12).  Numbers beyond them are refused before anything
#: is derived (1e308 or 1e-308 overflowed in the derivation or the solver).
NUMBER_BOUNDS: dict[str, tuple[float, float, str]] = {
    "--wheel-base": (1e-3, 100.0, "m"),
    "--max-wheel-speed": (1e-3, 100.0, "m/s"),
    "--sample-time": (1e-4, RULES.period / RULES.min_samples, "s"),
    "--max-slip": (0.0, 0.99, "-"),
}


def _range(option: str, hi: float) -> str:
    lo, _, unit = NUMBER_BOUNDS[option]
    if option == "--max-slip":
        return f"a slip in [{lo:g}, {hi:g}]"
    return f"a number in [{lo:g}, {hi:g}] [{unit}]"


def check_numbers(robot: Mapping[str, Any], rules: Rules = RULES) -> None:
    """Refuse numbers no design can be derived from (see :func:`derive_design`, Raises).

    ``robot`` maps ``wheel_base``, ``max_wheel_speed``, ``sample_time`` and optionally
    ``max_slip`` and ``name`` (the parameters of :func:`derive_design`) to their values.
    """
    sample_time = robot["sample_time"]
    name = robot.get("name", DEFAULT_NAME)
    numbers = {
        "--wheel-base": robot["wheel_base"],
        "--max-wheel-speed": robot["max_wheel_speed"],
        "--sample-time": sample_time,
        "--max-slip": robot.get("max_slip", DEFAULT_MAX_SLIP),
    }
    for option, value in numbers.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            msg = f"{option}: expected a number, found {value!r}"
            raise UsageError(msg)
        if not math.isfinite(value):
            msg = f"{option}: expected a finite number, found {value!r}"
            raise UsageError(msg)
    for option, value in numbers.items():
        lo, hi, _ = NUMBER_BOUNDS[option]
        if option == "--sample-time":  # too long: said in the trajectory's words, below
            hi = rules.period / rules.min_samples
            if value > hi:
                continue
        if not lo <= value <= hi:
            msg = f"{option}: expected {_range(option, hi)}, found {value:g}"
            raise UsageError(msg)
    if not isinstance(name, str) or not _NAME.match(name) or len(name) > 100:
        msg = (
            f"--name: expected letters, digits, '_', '.' or '-' (first a letter or digit, at "
            f"most 100), found {name!r}"
        )
        raise UsageError(msg)
    if sample_time * rules.min_samples > rules.period:
        msg = (
            f"--sample-time: {sample_time:g} s is too long for the trajectory (a slalom of "
            f"period {rules.period:g} s over {rules.duration:g} s needs T_m <= "
            f"{rules.period / rules.min_samples:g} s, {rules.min_samples} samples per period)"
        )
        raise UsageError(msg)


def derive_design(
    wheel_base: float,
    max_wheel_speed: float,
    sample_time: float,
    max_slip: float = DEFAULT_MAX_SLIP,
    *,
    name: str = DEFAULT_NAME,
    rules: Rules = RULES,
) -> Derived:
    """The config mapping of a robot from its wheel base b, top wheel speed v^M, control
    period T_m and largest slip i^M.

    The rules (constants in ``rules``, :class:`Rules`):

    1. slip range [0, i^M]: the robot may also not slip at all.
    2. v_ref^M, the fastest reference wheel speed, is the smallest of ``(1 - headroom)(1 -
       i^M) v^M`` (so eta_bar = headroom v^M > 0), the speed at which the design box turns
       ``turn_per_sample`` rad in one sample, T_m alpha_max = T_m (v_ref^M - v_ref^lo (1 -
       i^M)) / b, and the speed at which alpha_max = ``turn_rate``; v_ref^lo = ``lo_fraction``
       v_ref^M.  Rounded down to 3 digits (lo up), so the limits hold after rounding.
    3. Psi = (p, p, ``psi_heading``) with p = ``settle_time`` v_ref^lo; error_max =
       (``box_ratio`` p, ``box_ratio`` p, ``max_heading``).
    4. Q = diag(1/e_x^M^2, 1/e_y^M^2, 1/e_theta^M^2) and R = diag(1/eta_bar^2,
       (b/2)^2/eta_bar^2) (Bryson's rule: an error at the box's edge and a wheel correction
       of eta_bar cost the same): the weights the solver's scaling (S by error_max, Y by
       eta_bar) turns into O(1) blocks, whatever the robot's size and speed.
    5. Trajectory: a slalom at the middle of the range whose wheel speeds v +- b omega / 2 use
       ``trajectory_fill`` of it (omega at most ``omega_max``); T_m must give at least
       ``min_samples`` per period of omega_ref.
    6. Simulation: e(0) = (p/2, -p/2, psi_heading/3), inside Psi; position noise p/10 (at most
       1 cm).

    Raises
    ------
    UsageError
        A number that is not finite or outside its range (:data:`NUMBER_BOUNDS`: b, v^M in
        [1 mm, 100 m] and [1 mm/s, 100 m/s], T_m from 0.1 ms, i^M in [0, 0.99]), a sample time
        too long for the trajectory, or a name the config refuses; one line naming the option.
    """
    robot = {
        "wheel_base": wheel_base,
        "max_wheel_speed": max_wheel_speed,
        "sample_time": sample_time,
        "max_slip": max_slip,
        "name": name,
    }
    check_numbers(robot, rules)
    r = rules
    b, vmax, T, imax = (float(v) for v in (wheel_base, max_wheel_speed, sample_time, max_slip))
    by_headroom = (1.0 - r.headroom) * (1.0 - imax) * vmax
    # alpha_max = (hi - lo (1 - i^M)) / b with lo = lo_fraction hi
    per_hi = (1.0 - r.lo_fraction * (1.0 - imax)) / b
    limits = {
        "headroom": by_headroom,
        "turn per sample": r.turn_per_sample / (T * per_hi),
        "turn rate": r.turn_rate / per_hi,
    }
    limited_by = min(limits, key=limits.get)
    hi = _sig(limits[limited_by], how="down")
    lo = _sig(r.lo_fraction * hi, how="up")
    eta = vmax - hi / (1.0 - imax)
    p = _sig(r.settle_time * lo)
    psi = [p, p, r.psi_heading]
    emax = [_sig(r.box_ratio * p), _sig(r.box_ratio * p), r.max_heading]
    Q = [_sig(1.0 / e**2) for e in emax]
    R = [_sig(1.0 / eta**2), _sig((0.5 * b) ** 2 / eta**2)]
    speed = _sig(0.5 * (lo + hi))
    omega = _sig(min(r.trajectory_fill * (hi - lo) / b, r.omega_max))
    noise = _sig(min(p / 10.0, 0.01))
    data = {
        "name": name,
        "robot": {"wheel_base": b, "max_wheel_speed": vmax},
        "sample_time": T,
        "design": {
            "wheel_speed_ref": [lo, hi],
            "slip": [0.0, imax],
            "error_max": emax,
            "performance_box": psi,
            "Q": Q,
            "R": R,
        },
        "trajectory": {
            "kind": "sinusoid",
            "duration": r.duration,
            "speed": speed,
            "omega_amplitude": omega,
            "period": r.period,
        },
        "simulation": {
            "initial_error": [_sig(p / 2), -_sig(p / 2), _sig(r.psi_heading / 3)],
            "slip": {"kind": "paper", "period_right": 17.0, "period_left": 23.0},
            "noise": {"position_std": noise, "heading_std": 0.005, "slip_std": 0.01},
            "runs": 20,
            "seed": 0,
        },
        "controllers": {
            "canudas": {"zeta": 0.6, "beta": 1.0},
            "slip_compensated": {"zeta": 0.6, "beta": 1.0},
            "adaptive": {},
        },
    }
    numbers = (
        f"given to slipbench init: wheel base {b:g} m, max wheel speed {vmax:g} m/s, sample "
        f"time {T:g} s, largest slip {imax:g}"
    )
    why = {
        "headroom": f"the headroom rule, eta_bar = {r.headroom:g} v^M",
        "turn per sample": f"the turn per sample, T_m alpha_max <= {r.turn_per_sample:g} rad",
        "turn rate": f"the turn rate of the design box, alpha_max <= {r.turn_rate:g} rad/s",
    }[limited_by]
    alpha_max = (hi - lo * (1.0 - imax)) / b
    notes = (
        f"Derived by slipbench init (docs/guide/robot.md): slip [0, i^M]; v_ref^M = {hi:g} m/s, "
        f"set by {why} (eta_bar = {eta:.4g} m/s, alpha_max = {alpha_max:.4g} rad/s), v_ref^lo "
        f"= {r.lo_fraction:g} v_ref^M; Psi's positions {r.settle_time:g} s x v_ref^lo, "
        f"error_max {r.box_ratio:g} x Psi; Q and R by Bryson's rule from error_max and "
        f"eta_bar; a slalom inside the reference range."
    )
    return Derived(data, limited_by, float(eta), numbers, notes)


def rules_with(**changes: float) -> Rules:
    """:data:`RULES` with some constants changed (names checked)."""
    known = {f.name for f in fields(Rules)}
    unknown = sorted(set(changes) - known)
    if unknown:
        msg = f"unknown rule(s) {', '.join(unknown)}; expected some of {', '.join(sorted(known))}"
        raise ValueError(msg)
    return Rules(**{**RULES.__dict__, **changes})
