"""Starting configs for real robots, and the commented YAML ``slipbench init`` writes.

Each preset is a set of ``--set``-style overrides of the paper config: the robot's published
geometry and speed limit, its usual controller rate, and design bounds, a trajectory and a
simulation sized for it.  Every preset certifies (``configs/robots/`` holds their output and
is part of ``slipbench regress``).  The values are the public datasheets' as far as we know
them: check them against your unit before trusting a design.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from pydantic import BaseModel

from slipbench.config.derive import (
    DEFAULT_MAX_SLIP,
    DEFAULT_NAME,
    Derived,
    check_numbers,
    derive_design,
)
from slipbench.config.load import parse_config
from slipbench.config.schema import Config
from slipbench.errors import DesignError, UsageError

__all__ = [
    "PAPER",
    "PRESETS",
    "InitResult",
    "Preset",
    "check_init",
    "derive_wheel_speed_ref",
    "init_from_numbers",
    "init_result",
    "render_config",
    "render_derived",
]

#: The paper's setup (section 4 and Table 1): the reference every comment quotes.
PAPER: dict[str, Any] = {
    "name": "paper",
    "robot": {"wheel_base": 0.5, "max_wheel_speed": 2.5},
    "sample_time": 0.1,
    "design": {
        "wheel_speed_ref": [0.4, 1.5],
        "slip": [0.1, 0.3],
        "error_max": [1.0, 1.0, 0.52],
        "performance_box": [0.3, 0.3, 0.17],
        "Q": [1.0, 1.0, 0.1],
        "R": [10.0, 10.0],
    },
    "trajectory": {"kind": "paper", "duration": 60.0, "period_right": 20.0, "period_left": 13.0},
    "simulation": {
        "initial_error": [0.2, -0.2, 0.1],
        "slip": {"kind": "paper", "period_right": 17.0, "period_left": 23.0},
        "noise": {"position_std": 0.01, "heading_std": 0.005, "slip_std": 0.01},
        "runs": 20,
        "seed": 0,
    },
}


@dataclass(frozen=True)
class Preset:
    """A robot preset: where its numbers come from, and the overrides of :data:`PAPER`."""

    title: str
    source: str
    overrides: Mapping[str, Any] = field(default_factory=dict)


_THREE = {
    "canudas": {"zeta": 0.6, "beta": 1.0},
    "slip_compensated": {"zeta": 0.6, "beta": 1.0},
    "adaptive": {},
}


def _turtlebot3(
    model: str, *, wheel_base: float, max_wheel_speed: float, v_ref_hi: float, speed: float
) -> Preset:
    """The two TurtleBot3 presets differ only in their geometry, speed limit and reference."""
    return Preset(
        f"ROBOTIS TurtleBot3 {model}",
        f"ROBOTIS e-Manual, TurtleBot3 specifications: max translational velocity "
        f"{max_wheel_speed:g} m/s; wheel separation {wheel_base:.3f} m (turtlebot3_description); "
        "20 Hz velocity loop",
        {
            "robot": {"wheel_base": wheel_base, "max_wheel_speed": max_wheel_speed},
            "sample_time": 0.05,
            "design": {
                "wheel_speed_ref": [0.05, v_ref_hi],
                "slip": [0.0, 0.15],
                "error_max": [0.3, 0.3, 0.5],
                "performance_box": [0.05, 0.05, 0.15],
                "R": [1.0, 1.0],
            },
            "trajectory": {
                "kind": "sinusoid",
                "duration": 20.0,
                "speed": speed,
                "omega_amplitude": 0.3,
                "period": 10.0,
            },
            "simulation": {
                "initial_error": [0.02, -0.02, 0.05],
                "noise": {"position_std": 0.002, "heading_std": 0.005, "slip_std": 0.01},
            },
            "controllers": _THREE,
        },
    )


PRESETS: dict[str, Preset] = {
    "paper": Preset("The paper's robot (section 4, Table 1)", "the paper", {}),
    "turtlebot3_burger": _turtlebot3(
        "Burger", wheel_base=0.160, max_wheel_speed=0.22, v_ref_hi=0.12, speed=0.08
    ),
    "turtlebot3_waffle_pi": _turtlebot3(
        "Waffle Pi", wheel_base=0.287, max_wheel_speed=0.26, v_ref_hi=0.15, speed=0.1
    ),
    "jackal": Preset(
        "Clearpath Robotics Jackal UGV",
        "Clearpath Jackal datasheet: max speed 2.0 m/s; track about 0.376 m "
        "(jackal_control wheel_separation); 50 Hz control loop",
        {
            "robot": {"wheel_base": 0.376, "max_wheel_speed": 2.0},
            "sample_time": 0.02,
            "design": {
                "wheel_speed_ref": [0.3, 1.3],
                "slip": [0.05, 0.3],
                "performance_box": [0.2, 0.2, 0.15],
            },
            "trajectory": {
                "kind": "sinusoid",
                "duration": 20.0,
                "speed": 0.8,
                "omega_amplitude": 0.8,
                "period": 10.0,
            },
            "simulation": {"initial_error": [0.1, -0.1, 0.05]},
            "controllers": _THREE,
        },
    ),
    "pioneer3dx": Preset(
        "Adept MobileRobots Pioneer 3-DX",
        "Pioneer 3-DX datasheet: max forward speed 1.2 m/s; wheel base about 0.33 m; "
        "ARIA's 100 ms cycle run at 50 ms",
        {
            "robot": {"wheel_base": 0.33, "max_wheel_speed": 1.2},
            "sample_time": 0.05,
            "design": {
                "wheel_speed_ref": [0.2, 0.8],
                "slip": [0.05, 0.25],
                "error_max": [0.6, 0.6, 0.52],
                "performance_box": [0.15, 0.15, 0.15],
            },
            "trajectory": {
                "kind": "sinusoid",
                "duration": 20.0,
                "speed": 0.5,
                "omega_amplitude": 0.6,
                "period": 10.0,
            },
            "simulation": {"initial_error": [0.07, -0.07, 0.05]},
            "controllers": _THREE,
        },
    ),
    "warehouse_amr": Preset(
        "A generic warehouse AMR (not a datasheet: typical of 1.5 m/s differential-drive AMRs)",
        "generic: wheel base 0.5 m, max wheel speed 1.5 m/s, 100 Hz control loop",
        {
            "robot": {"wheel_base": 0.5, "max_wheel_speed": 1.5},
            "sample_time": 0.01,
            "design": {
                "wheel_speed_ref": [0.2, 1.0],
                "slip": [0.0, 0.2],
                "error_max": [0.5, 0.5, 0.4],
                "performance_box": [0.1, 0.1, 0.1],
            },
            "trajectory": {
                "kind": "sinusoid",
                "duration": 20.0,
                "speed": 0.6,
                "omega_amplitude": 0.5,
                "period": 10.0,
            },
            "simulation": {"initial_error": [0.05, -0.05, 0.05]},
            "controllers": _THREE,
        },
    ),
}


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        # a section with its own ``kind`` (a trajectory, a slip process) replaces the old one
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping) and "kind" not in value:
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def preset_mapping(name: str) -> dict[str, Any]:
    """The raw config mapping of preset ``name`` (see :data:`PRESETS`)."""
    data = _merge(PAPER, PRESETS[name].overrides)
    data["name"] = name
    return data


def derive_wheel_speed_ref(
    config: Config, margin: float = 0.1, floor: float = 0.01
) -> tuple[float, float]:
    """``design.wheel_speed_ref`` that contains the trajectory's reference wheel speeds
    ``v +- b omega / 2``, widened by ``margin`` of their span on each side (at least ``floor``
    m/s), the lower bound kept >= ``floor`` [m/s]."""
    from slipbench.closedloop import trajectories

    t = trajectories.time_grid(trajectories.duration_of(config.trajectory), config.sample_time)
    robot = config.robot
    ref = trajectories.reference_wheels(
        config.trajectory, t, robot.wheel_base, config.design.wheel_speed_ref, robot.wheel_radius
    )
    lo, hi = float(ref.min()), float(ref.max())
    pad = max(margin * (hi - lo), floor)
    return round(max(lo - pad, floor), 4), round(hi + pad, 4)


def _flow(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}" if "e" not in f"{value:g}" else repr(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in value.items()) + "}"
    return str(value)


def _diagonal(value: Any) -> Any:
    """A diagonal matrix as the list of its diagonal (how the configs write Q and R)."""
    if (
        isinstance(value, list | tuple)
        and value
        and all(isinstance(r, list | tuple) for r in value)
    ):
        n = len(value)
        if all(value[i][j] == 0 for i in range(n) for j in range(n) if i != j):
            return [value[i][i] for i in range(n)]
    return value


def _kinds(section: type[BaseModel]) -> tuple[str, ...]:
    from slipbench.closedloop.trajectories import SLIP_KINDS, TRAJECTORY_KINDS

    for table in (TRAJECTORY_KINDS, SLIP_KINDS):
        if any(k.model is section for k in table.values()):
            return tuple(table)
    return ()


def _lines(model: BaseModel, paper: Mapping[str, Any] | None, indent: int) -> list[str]:
    out = []
    pad = "  " * indent
    shown = model.model_dump().keys()  # a key a dump leaves out at its default (the plant's)
    for key, info in type(model).model_fields.items():
        if key not in shown:
            continue
        value = getattr(model, key)
        ref = paper.get(key) if isinstance(paper, Mapping) else None
        if isinstance(value, BaseModel) and type(value).model_fields:
            title = (info.description or "").split(";")[0]
            out.append(f"{pad}{key}:" + (f"  # {title}" if title else ""))
            out += _lines(value, ref if isinstance(ref, Mapping) else None, indent + 1)
            continue
        if isinstance(value, BaseModel):  # a controller without parameters
            out.append(f"{pad}{key}: {{}}  # {info.description or ''}".rstrip())
            continue
        if value is None:
            continue
        dumped = _diagonal(value.model_dump() if isinstance(value, BaseModel) else value)
        text = _flow(dumped)
        comment = info.description or ""
        if key == "kind":
            comment = "one of: " + ", ".join(_kinds(type(model)))
        if ref is not None and not isinstance(ref, Mapping):
            comment += f" (paper: {_flow(_diagonal(ref))})"
        out.append(f"{pad}{key}: {text}" + (f"  # {comment}" if comment else ""))
    return out


def _render(config: Config, title: str, source: str, note: str = "") -> str:
    """The commented YAML of ``config`` under the header naming ``title`` and ``source``."""
    paper = {**PAPER, "controllers": None}
    source = textwrap.fill(
        f"Source of the robot's numbers: {source}.",
        width=97,
        initial_indent="# ",
        subsequent_indent="# ",
    )
    head = (
        f"# slipbench config: {title}.\n"
        f"{source}\n"
        "# Units: m, s, rad, m/s; slip is dimensionless. Every key says what it means and, in\n"
        "# parentheses, the paper's value. `slipbench synth` checks this design and, when it\n"
        "# cannot be certified, says which key to change and to what.\n"
    )
    return head + note + "\n".join(_lines(config, paper, 0)) + "\n"


def render_config(name: str, *, from_trajectory: bool = False) -> str:
    """The commented YAML of preset ``name``: every key with its value, unit and meaning, and
    the paper's value; ``from_trajectory`` derives ``design.wheel_speed_ref`` from the
    trajectory (:func:`derive_wheel_speed_ref`)."""
    preset = PRESETS[name]
    data = preset_mapping(name)
    config = parse_config(data, f"preset {name}")
    note = ""
    if from_trajectory:
        lo, hi = derive_wheel_speed_ref(config)
        data["design"] = {**data["design"], "wheel_speed_ref": [lo, hi]}
        config = parse_config(data, f"preset {name}")
        note = (
            "# design.wheel_speed_ref: derived from the trajectory (v +- b omega / 2 over the "
            "reference, widened by 10 % of its span on each side, at least 0.01 m/s).\n"
        )
    return _render(config, preset.title, preset.source, note)


@dataclass(frozen=True, eq=False)
class InitResult:
    """What ``slipbench init`` writes, and whether its design certified.

    Attributes
    ----------
    text : str
        The commented YAML config (also ``str(result)``).
    name : str
        The config's name.
    certified : bool or None
        True: the design was solved and certified before writing; False: it was solved and did
        not certify (``reason`` says why); None: a preset, not solved here (every preset
        certifies: ``configs/robots/`` is part of ``slipbench regress``).
    mu : float or None
        The certified cost bound.
    rung : int or None
        Which attempt of the settings ladder certified (1: the first).
    attempt : str
        That attempt's form, solver and settings.
    reason : str
        Why the design did not certify (the solve's one-line error), else empty.
    gains : CertifiedGains or None
        The certified design (nothing is written for it).
    """

    text: str
    name: str
    certified: bool | None = None
    mu: float | None = None
    rung: int | None = None
    attempt: str = ""
    reason: str = ""
    gains: Any = field(default=None, repr=False)

    def __str__(self) -> str:
        return self.text


def _verdict(result: InitResult) -> str:
    """The header's sentence on the solve done before writing."""
    if result.certified:
        text = (
            f"Certified when written: mu = {result.mu:.6g} (the certificate passed), with rung "
            f"{result.rung} of the settings ladder ({result.attempt})."
        )
    else:
        text = (
            f"Did not certify when written: {result.reason}. `slipbench synth` on this file "
            "prints the changes that make it certify."
        )
    return textwrap.fill(text, width=97, initial_indent="# ", subsequent_indent="# ") + "\n"


def render_derived(derived: Derived, result: InitResult) -> str:
    """The commented YAML of a derived design, whose header says how it was derived and what
    the solve before writing gave (``result``'s verdict)."""
    config = parse_config(derived.data, "slipbench init")
    notes = textwrap.fill(derived.notes, width=97, initial_indent="# ", subsequent_indent="# ")
    title = f"{config.name}, derived from the robot's own numbers"
    return _render(config, title, derived.numbers, _verdict(result) + notes + "\n")


def _short(exc: DesignError) -> str:
    """The solve's error in one clause (without the list of every attempt)."""
    return str(exc).split(" (tried ")[0].rstrip(".")


def init_from_numbers(
    solve: Callable[[Config], Any],
    wheel_base: float,
    max_wheel_speed: float,
    sample_time: float,
    max_slip: float | None = None,
    *,
    name: str | None = None,
) -> InitResult:
    """Derive a design from a robot's numbers (:func:`~slipbench.config.derive.derive_design`),
    solve it with ``solve`` (the public ``slipbench.api.synthesize``: a fresh problem, the
    settings ladder, the certificate) and render it with the outcome in its header.

    A design that does not certify is still rendered, its header saying why; the caller
    decides what to do with it (``slipbench init`` writes it and exits 3).

    Raises
    ------
    UsageError
        For numbers the derivation refuses (see ``derive_design``).
    """
    derived = derive_design(
        wheel_base,
        max_wheel_speed,
        sample_time,
        DEFAULT_MAX_SLIP if max_slip is None else max_slip,
        name=DEFAULT_NAME if name is None else name,
    )
    config = parse_config(derived.data, "slipbench init")
    try:
        gains = solve(config)
    except DesignError as exc:
        result = InitResult("", config.name, False, reason=_short(exc))
    else:
        last = gains.attempts[-1] if gains.attempts else ""
        result = InitResult(
            "",
            config.name,
            True,
            float(gains.mu),
            max(len(gains.attempts), 1),
            last.rsplit(": ", 1)[0],
            gains=gains,
        )
    return replace(result, text=render_derived(derived, result))


def check_init(
    robot: str | None = None, *, from_trajectory: bool = False, **numbers: Any
) -> dict[str, Any] | None:
    """Check the arguments of ``slipbench init`` without solving anything: None for a preset
    (``robot``, default ``"paper"``), else the robot's numbers with their defaults filled in.

    ``numbers``: ``wheel_base``, ``max_wheel_speed``, ``sample_time``, ``max_slip``, ``name``
    (None: not given).

    Raises
    ------
    UsageError
        An unknown preset; a preset (or ``from_trajectory``) together with numbers; numbers
        without all of the three needed; numbers the derivation refuses.
    """
    unknown = sorted(set(numbers) - set(_OPTION))
    if unknown:
        msg = f"unknown robot number(s) {', '.join(unknown)}"
        raise TypeError(msg)
    given = [_OPTION[k] for k, v in numbers.items() if v is not None]
    if not given:
        robot = "paper" if robot is None else robot
        if robot not in PRESETS:
            msg = f"--robot {robot!r}: expected one of {', '.join(PRESETS)}"
            raise UsageError(msg)
        return None
    if robot is not None or from_trajectory:
        what = "--robot" if robot is not None else "--from-trajectory"
        msg = (
            f"{what} is for a preset and {', '.join(given)} for a robot's own numbers: give "
            "one or the other"
        )
        raise UsageError(msg)
    needed = ("wheel_base", "max_wheel_speed", "sample_time")
    if missing := [_OPTION[k] for k in needed if numbers.get(k) is None]:
        msg = (
            f"a robot's own numbers need {', '.join(_OPTION[k] for k in needed)}; missing "
            f"{', '.join(missing)}"
        )
        raise UsageError(msg)
    full = {k: numbers.get(k) for k in _OPTION}
    full["max_slip"] = DEFAULT_MAX_SLIP if full["max_slip"] is None else full["max_slip"]
    full["name"] = DEFAULT_NAME if full["name"] is None else full["name"]
    check_numbers(full)
    return full


def init_result(
    solve: Callable[[Config], Any],
    robot: str | None = None,
    *,
    from_trajectory: bool = False,
    log: Callable[[str], None] | None = None,
    **numbers: Any,
) -> InitResult:
    """What ``slipbench init`` writes (see ``slipbench.api.init_config``): preset ``robot``
    (default ``"paper"``), or, when any of ``numbers`` is given, the design derived from them
    and solved with ``solve`` (``log(line)`` first).  Raises as :func:`check_init`."""
    full = check_init(robot, from_trajectory=from_trajectory, **numbers)
    if full is None:
        robot = "paper" if robot is None else robot
        return InitResult(render_config(robot, from_trajectory=from_trajectory), robot)
    if log is not None:
        log(f"solving problem (40) for the design derived for {full['name']!r} (seconds) ...")
    return init_from_numbers(solve, **full)


_OPTION = {
    "wheel_base": "--wheel-base",
    "max_wheel_speed": "--max-wheel-speed",
    "sample_time": "--sample-time",
    "max_slip": "--max-slip",
    "name": "--name",
}
