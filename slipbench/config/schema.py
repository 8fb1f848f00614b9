"""The one configuration model of slipbench, and the YAML edge that fills it.

A YAML file is read once (:func:`load_config`), ``--set dotted.key=value`` overrides are applied
to the raw mapping (:func:`apply_overrides`), and the result is validated by the frozen, strict
pydantic model :class:`Config`.  Every later stage receives a validated ``Config`` and never sees
YAML again.

The model checks *form*: key names, types, shapes and finiteness.  Whether a design is
*meaningful* (bounds ordered, slip below one, Q PSD, ...) is decided by
:func:`slipbench.design.spec.DesignSpec.from_config`, which refuses with the numbers.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError

from slipbench.errors import ConfigError

__all__ = [
    "Config",
    "Design",
    "Robot",
    "apply_overrides",
    "config_sha256",
    "format_validation_error",
    "load_config",
    "parse_config",
]

# A number: int or float, never a string or a bool, never NaN or infinity.
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Pair = tuple[Number, Number]
Triple = tuple[Number, Number, Number]


def _square_matrix(n: int):
    """Accept a diagonal (n numbers) or a full n×n nested list; return an n×n tuple."""

    def convert(value: Any) -> Any:
        if isinstance(value, list | tuple) and len(value) == n:
            if all(isinstance(v, list | tuple) for v in value):
                if all(len(v) == n for v in value):
                    return tuple(tuple(row) for row in value)
                return value  # wrong row length: let the tuple type report it
            if not any(isinstance(v, list | tuple) for v in value):
                return tuple(tuple(value[i] if i == j else 0.0 for j in range(n)) for i in range(n))
        msg = f"{n} numbers (the diagonal) or a full {n}x{n} list"
        raise ValueError(msg)

    return BeforeValidator(convert)


Matrix3 = Annotated[tuple[Triple, Triple, Triple], _square_matrix(3)]
Matrix2 = Annotated[tuple[Pair, Pair], _square_matrix(2)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Robot(_Strict):
    """Geometry and actuator limit of the differential-drive robot."""

    wheel_base: Number = Field(description="b: distance between the wheel centres [m].")
    max_wheel_speed: Number = Field(
        description="v^M: largest linear wheel speed the actuators deliver [m/s] (Table 1)."
    )


class Design(_Strict):
    """Bounds and weights of the LMI problem (40)."""

    wheel_speed_ref: Pair = Field(
        description="[lo, hi] bounds of both reference wheel speeds v_r^ref, v_l^ref [m/s]."
    )
    slip: Pair = Field(description="[lo, hi] bounds of both slips i_r, i_l [-], 0 <= lo <= hi < 1.")
    error_max: Triple = Field(
        description="State box (37): max |e_x| [m], |e_y| [m], |e_theta| [rad]."
    )
    performance_box: Triple = Field(
        description="Half-widths of the performance region Psi (39): e_x [m], e_y [m], "
        "e_theta [rad]."
    )
    Q: Matrix3 = Field(
        description="State weight Q (3x3, PSD); a list of 3 numbers is its diagonal."
    )
    R: Matrix2 = Field(description="Input weight R (2x2, PD); a list of 2 numbers is its diagonal.")
    model: Literal["paper", "jacobian"] = Field(
        default="paper",
        description="paper: A_gamma of (14) with the paper's alpha_r; jacobian: the Jacobian of "
        "(7) at e=0, u=0, alpha = omega_ref.",
    )
    solver: Literal["clarabel", "scs"] = Field(
        default="clarabel", description="Conic solver cvxpy hands problem (40) to."
    )


# ---------------------------------------------------------------------------- closed loop

Duration = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]
Period = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]
NonNegative = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]


class PaperTrajectory(_Strict):
    """Both reference wheel speeds sweep the full design range ``design.wheel_speed_ref``.

    ``v_w^ref(t) = c + a sin(2 pi t / period_w + phase_w)`` with c, a the centre and half-width
    of the range (``span`` = 1 uses all of it), right phase 0, left phase pi/2.
    """

    kind: Literal["paper"]
    duration: Duration = Field(60.0, description="Length of the experiment [s].")
    period_right: Period = Field(20.0, description="Period of v_r^ref [s].")
    period_left: Period = Field(13.0, description="Period of v_l^ref [s].")
    span: Annotated[float, Field(strict=True, gt=0, le=1)] = Field(
        1.0, description="Fraction of the design range swept [-]."
    )


class LineTrajectory(_Strict):
    """A straight line at constant speed."""

    kind: Literal["line"]
    duration: Duration = Field(60.0, description="Length of the experiment [s].")
    speed: Number = Field(1.0, description="Reference speed v_ref [m/s].")


class CircleTrajectory(_Strict):
    """A circle at constant speed; positive radius turns left (counter-clockwise)."""

    kind: Literal["circle"]
    duration: Duration = Field(60.0, description="Length of the experiment [s].")
    speed: Number = Field(1.0, description="Reference speed v_ref [m/s].")
    radius: Number = Field(2.0, description="Signed turn radius [m].")


class FigureEightTrajectory(_Strict):
    """Two tangent circles of equal radius, driven alternately left and right."""

    kind: Literal["figure_eight"]
    duration: Duration = Field(60.0, description="Length of the experiment [s].")
    speed: Number = Field(1.0, description="Reference speed v_ref [m/s].")
    radius: Number = Field(2.0, description="Radius of each loop [m] (> 0).")


class SinusoidTrajectory(_Strict):
    """Constant speed with a sinusoidal turn rate: a slalom."""

    kind: Literal["sinusoid"]
    duration: Duration = Field(60.0, description="Length of the experiment [s].")
    speed: Number = Field(1.0, description="Reference speed v_ref [m/s].")
    omega_amplitude: Number = Field(0.5, description="Amplitude of omega_ref [rad/s].")
    period: Period = Field(10.0, description="Period of omega_ref [s].")


Trajectory = Annotated[
    PaperTrajectory
    | LineTrajectory
    | CircleTrajectory
    | FigureEightTrajectory
    | SinusoidTrajectory,
    Field(discriminator="kind"),
]
TRAJECTORY_KINDS = ("paper", "line", "circle", "figure_eight", "sinusoid")


class PaperSlip(_Strict):
    """Both true slips sweep the full design range ``design.slip`` (the paper's Fig. 4b).

    ``i_w(t) = c + a sin(2 pi t / period_w + phase_w)``, right phase 0, left phase pi/2.
    """

    kind: Literal["paper"]
    period_right: Period = Field(17.0, description="Period of i_r [s].")
    period_left: Period = Field(23.0, description="Period of i_l [s].")


class ConstantSlip(_Strict):
    """Constant true slips."""

    kind: Literal["constant"]
    value: Pair = Field((0.2, 0.2), description="[i_r, i_l] [-].")


class SinusoidSlip(_Strict):
    """``i_w(t) = mean_w + amplitude_w sin(2 pi t / period_w)``."""

    kind: Literal["sinusoid"]
    mean: Pair = Field((0.2, 0.2), description="[i_r, i_l] means [-].")
    amplitude: Pair = Field((0.1, 0.1), description="[i_r, i_l] amplitudes [-].")
    period: tuple[Period, Period] = Field((20.0, 30.0), description="[i_r, i_l] periods [s].")


class RandomWalkSlip(_Strict):
    """A random walk per run and wheel, folded (reflected) into the design slip range."""

    kind: Literal["random_walk"]
    start: Pair = Field((0.2, 0.2), description="[i_r, i_l] at t = 0 [-].")
    step_std: NonNegative = Field(0.02, description="Diffusion: std of the change per sqrt(s).")


SlipProcess = Annotated[
    PaperSlip | ConstantSlip | SinusoidSlip | RandomWalkSlip, Field(discriminator="kind")
]
SLIP_KINDS = ("paper", "constant", "sinusoid", "random_walk")


class Noise(_Strict):
    """Measurement noise, Gaussian and independent per sample, run and channel."""

    position_std: NonNegative = Field(0.01, description="Std of measured x and y [m].")
    heading_std: NonNegative = Field(0.005, description="Std of measured theta [rad].")
    slip_std: NonNegative = Field(
        0.01, description="Std of the slip estimate the controllers receive [-]."
    )


class Simulation(_Strict):
    """The Monte Carlo closed loop."""

    initial_error: Triple = Field(
        (0.2, -0.2, 0.1), description="e(0) = [e_x, e_y, e_theta] [m, m, rad]."
    )
    slip: SlipProcess = Field(default_factory=lambda: PaperSlip(kind="paper"))
    noise: Noise = Field(default_factory=Noise)
    runs: Annotated[int, Field(strict=True, ge=1)] = Field(
        20, description="Monte Carlo runs for compare."
    )
    seed: Annotated[int, Field(strict=True, ge=0)] = Field(0, description="Root seed.")
    divergence_limit: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)] = Field(
        5.0, description="A run whose error norm |e| exceeds this [m, rad] is stopped, diverged."
    )


class BaselineParams(_Strict):
    """Gains of the Canudas de Wit law [8]: k1 = k3 = 2 zeta sqrt(omega_ref^2 + beta v_ref^2)."""

    zeta: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)] = Field(
        0.6, description="Damping [-]."
    )
    beta: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)] = Field(
        1.0, description="k2 = beta [1/m^2]: the turn-rate term is beta v_ref e_y [rad/s]."
    )


class AdaptiveParams(_Strict):
    """The paper's adaptive law (42)-(44) takes no parameters beyond the artefact."""


class Controllers(_Strict):
    """The controllers to compare; a controller left out is not run."""

    canudas: BaselineParams | None = None
    canudas_nonlinear: BaselineParams | None = None
    slip_compensated: BaselineParams | None = None
    adaptive: AdaptiveParams | None = None
    adaptive_lp: AdaptiveParams | None = None

    def enabled(self) -> dict[str, BaseModel]:
        """Name -> parameters of the controllers listed (in the fixed order of the fields)."""
        return {k: v for k in type(self).model_fields if (v := getattr(self, k)) is not None}


CONTROLLER_NAMES = ("canudas", "canudas_nonlinear", "slip_compensated", "adaptive", "adaptive_lp")


def _all_controllers() -> Controllers:
    b = BaselineParams()
    a = AdaptiveParams()
    return Controllers(
        canudas=b, canudas_nonlinear=b, slip_compensated=b, adaptive=a, adaptive_lp=a
    )


class Config(_Strict):
    """A whole slipbench experiment."""

    name: str = Field(
        pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$",
        max_length=100,
        description="Experiment name; the artefact is artifacts/<name>.h5.",
    )
    robot: Robot
    sample_time: Number = Field(description="T_m: controller sampling period [s].")
    design: Design
    trajectory: Trajectory = Field(default_factory=lambda: PaperTrajectory(kind="paper"))
    simulation: Simulation = Field(default_factory=Simulation)
    controllers: Controllers = Field(default_factory=_all_controllers)

    def design_dict(self) -> dict[str, Any]:
        """The design-relevant part of the config (what the gains depend on), JSON-ready."""
        return self.model_dump(mode="json", include={"robot", "sample_time", "design"})


_UNION_TAGS = set(TRAJECTORY_KINDS) | set(SLIP_KINDS)


# ---------------------------------------------------------------------------- YAML edge


class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe YAML loader that rejects duplicate keys instead of keeping the last one."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False):
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            mark = key_node.start_mark
            msg = f"duplicate key {key!r} at line {mark.line + 1}"
            raise yaml.constructor.ConstructorError(None, None, msg, mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def read_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping from ``path``; every failure is a one-line :class:`ConfigError`."""
    path = Path(path)
    if not path.exists():
        msg = f"{path}: no such file"
        raise ConfigError(msg)
    if path.is_dir():
        msg = f"{path}: is a directory, expected a YAML file"
        raise ConfigError(msg)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        msg = f"{path}: cannot read: {exc}"
        raise ConfigError(msg) from exc
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        msg = f"{path}: malformed YAML{where}: {problem}"
        raise ConfigError(msg) from exc
    if data is None:
        msg = f"{path}: empty file, expected a YAML mapping with keys name, robot, ..."
        raise ConfigError(msg)
    if not isinstance(data, dict):
        msg = f"{path}: expected a YAML mapping at the top level, found {type(data).__name__}"
        raise ConfigError(msg)
    return data


def _parse_override(item: str) -> tuple[list[str], Any]:
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key:
        msg = f"--set {item!r}: expected dotted.key=value"
        raise ConfigError(msg)
    try:
        value = yaml.load(raw, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        msg = f"--set {key}: value {raw!r} is not valid YAML: {problem}"
        raise ConfigError(msg) from exc
    return key.split("."), value


def apply_overrides(data: Mapping[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Return a copy of ``data`` with ``--set dotted.key=value`` overrides applied.

    Parameters
    ----------
    data
        The raw mapping read from YAML.
    overrides
        Items ``"a.b.c=value"``; the value is parsed as YAML (``[5,5]`` is a list).  An integer
        path component indexes a list (``design.slip.1=0.4``).  Missing mappings on the path are
        created; whether a key is known is decided by validation, which names it.

    Raises
    ------
    ConfigError
        On a malformed item, an unparsable value, or a path through a non-container.
    """
    result = _deep_copy(data)
    for item in overrides:
        parts, value = _parse_override(item)
        node: Any = result
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                try:
                    index = int(part)
                except ValueError:
                    msg = f"--set {'.'.join(parts)}: {where[: -len(part) - 1]} is a list; "
                    msg += f"expected an index, found {part!r}"
                    raise ConfigError(msg) from None
                if not -len(node) <= index < len(node):
                    msg = f"--set {'.'.join(parts)}: index {index} out of range for a list of "
                    msg += f"{len(node)}"
                    raise ConfigError(msg)
                if last:
                    node[index] = value
                else:
                    node = node[index]
            elif isinstance(node, dict):
                if last:
                    node[part] = value
                else:
                    node = node.setdefault(part, {})
            else:
                msg = f"--set {'.'.join(parts)}: {where[: -len(part) - 1]} is a "
                msg += f"{type(node).__name__}, not a mapping or list"
                raise ConfigError(msg)
    return result


def _deep_copy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _deep_copy(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_deep_copy(v) for v in value]
    return value


def _describe(value: Any) -> str:
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def format_validation_error(
    exc: ValidationError, source: str, data: Mapping[str, Any] | None = None
) -> str:
    """One line naming the first invalid key, what was expected and what was found."""
    err = exc.errors(include_url=False)[0]
    parts = _clean_loc(err["loc"])
    loc = ".".join(parts)
    kind = err["type"]
    found = _describe(err.get("input"))
    if kind == "extra_forbidden":
        allowed = _allowed_keys(parts[:-1], data or {})
        hint = f" (allowed: {', '.join(allowed) or 'none'})"
        return f"{source}: {loc}: unknown key{hint}"
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        kinds = TRAJECTORY_KINDS if parts and parts[-1] == "trajectory" else SLIP_KINDS
        tag = err.get("ctx", {}).get("tag")
        what = f"found {tag!r}" if kind == "union_tag_invalid" else "found no 'kind'"
        return f"{source}: {loc}.kind: expected one of {', '.join(kinds)}; {what}"
    if kind == "missing":
        return f"{source}: {loc}: required key is missing"
    message = err["msg"]
    if message.startswith("Value error, "):
        message = "expected " + message.removeprefix("Value error, ")
    elif message.startswith("Input should be "):
        message = "expected " + message.removeprefix("Input should be ")
    return f"{source}: {loc}: {message}; found {found}"


def _clean_loc(loc: tuple) -> list[str]:
    """Drop pydantic's union-member tags (``trajectory.circle.radius`` -> ``trajectory.radius``)."""
    out: list[str] = []
    for part in loc:
        text = str(part)
        if text.startswith("function-"):
            continue
        if out and out[-1] in {"trajectory", "slip"} and text in _UNION_TAGS:
            continue
        if out and out[-1] in CONTROLLER_NAMES and text in {"BaselineParams", "AdaptiveParams"}:
            continue
        out.append(text)
    return out


def _allowed_keys(parts: list[str], data: Mapping[str, Any]) -> list[str]:
    """Field names of the model at ``parts``; for a tagged union, of the member ``kind`` picks."""
    model: Any = Config
    node: Any = data
    for part in parts:
        field = getattr(model, "model_fields", {}).get(part)
        if field is None:
            return []
        node = node.get(part, {}) if isinstance(node, dict) else {}
        model = field.annotation
        members = [m for m in getattr(model, "__args__", ()) if hasattr(m, "model_fields")]
        if members:
            kind = node.get("kind") if isinstance(node, dict) else None
            chosen = [
                m
                for m in members
                if "kind" in m.model_fields and kind in m.model_fields["kind"].annotation.__args__
            ]
            model = chosen[0] if chosen else members[0]
    return sorted(getattr(model, "model_fields", {}))


def parse_config(data: Mapping[str, Any], source: str = "config") -> Config:
    """Validate a raw mapping into a :class:`Config`; failures are :class:`ConfigError`."""
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, source, data)) from None


def load_config(path: Path | str, overrides: Iterable[str] = ()) -> Config:
    """Read, override and validate a config file: the only way the CLI obtains a config."""
    path = Path(path)
    data = apply_overrides(read_yaml(path), overrides)
    return parse_config(data, source=str(path))


def config_sha256(config: Config) -> str:
    """SHA-256 of the canonical JSON of the design-relevant config (robot, T_m, design)."""
    text = json.dumps(config.design_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def dump_yaml(config: Config) -> str:
    """The validated config as YAML (what the artefact stores as ``config_yaml``)."""
    return yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False, default_flow_style=None)
