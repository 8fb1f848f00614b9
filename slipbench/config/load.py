"""The YAML edge of the config: read a file once, apply ``--set`` overrides, validate, and say
what is wrong in one line naming the key, what was expected and what was found.

A YAML file is read once (:func:`read_yaml`), overrides are applied to the raw mapping
(:func:`apply_overrides`), and the result is validated by the frozen, strict model
:class:`~slipbench.config.schema.Config` (:func:`parse_config`).  Every later stage receives a
validated ``Config`` and never sees YAML again.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from slipbench.closedloop.controllers import registry
from slipbench.config.schema import CONTROLLER_NAMES, SLIP_NAMES, TRAJECTORY_NAMES, Config
from slipbench.errors import ConfigError
from slipbench.io import require_file

__all__ = [
    "Overrides",
    "apply_overrides",
    "canonical_sha256",
    "config_sha256",
    "dump_yaml",
    "format_validation_error",
    "load_config",
    "parse_config",
    "read_yaml",
    "yaml_mapping",
]

#: ``{"design.slip.1": 0.25}`` (values as Python objects), or ``["design.slip.1=0.25"]`` (the
#: ``--set`` form: values parsed as YAML).
Overrides = Mapping[str, Any] | Iterable[str]

_UNION_TAGS = set(TRAJECTORY_NAMES) | set(SLIP_NAMES)
_PARAM_TAGS = {e.params.__name__ for e in registry.entries()}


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


def yaml_mapping(text: str, source: str) -> dict[str, Any]:
    """Parse YAML text that must hold a mapping; every failure is a one-line ConfigError."""
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        msg = f"{source}: malformed YAML{where}: {problem}"
        raise ConfigError(msg) from exc
    if data is None:
        msg = f"{source}: empty file, expected a YAML mapping with keys name, robot, ..."
        raise ConfigError(msg)
    if not isinstance(data, dict):
        msg = f"{source}: expected a YAML mapping at the top level, found {type(data).__name__}"
        raise ConfigError(msg)
    return data


def read_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping from ``path``; every failure is a one-line :class:`ConfigError`."""
    path = require_file(path, ConfigError, missing="no such file", kind="a YAML file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        msg = f"{path}: cannot read: {exc}"
        raise ConfigError(msg) from exc
    return _anchor_paths(yaml_mapping(text, str(path)), path.parent)


def _anchor_paths(data: dict[str, Any], base: Path) -> dict[str, Any]:
    """Make a recorded trajectory's ``trajectory.path`` relative to the config file's folder
    (a path given by ``--set`` later stays relative to the working directory)."""
    import os

    traj = data.get("trajectory")
    if isinstance(traj, dict) and isinstance(traj.get("path"), str):
        p = traj["path"]
        if not os.path.isabs(p):
            data = {**data, "trajectory": {**traj, "path": os.path.normpath(str(base / p))}}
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


def _override_items(overrides: Overrides | None) -> list[tuple[list[str], Any]]:
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        return [(str(k).strip().split("."), _deep_copy(v)) for k, v in overrides.items()]
    if isinstance(overrides, str):
        overrides = [overrides]
    return [_parse_override(item) for item in overrides]


def apply_overrides(data: Mapping[str, Any], overrides: Overrides | None) -> dict[str, Any]:
    """Return a copy of ``data`` with dotted-key overrides applied.

    Parameters
    ----------
    data
        The raw mapping read from YAML.
    overrides
        A mapping ``{"a.b.c": value}``, or ``--set`` items ``"a.b.c=value"`` whose value is parsed
        as YAML (``[5,5]`` is a list).  An integer path component indexes a list
        (``design.slip.1=0.4``).  Missing mappings on the path are created; whether a key is
        known is decided by validation, which names it.

    Raises
    ------
    ConfigError
        On a malformed item, an unparsable value, or a path through a non-container.
    """
    result = _deep_copy(data)
    for parts, value in _override_items(overrides):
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
        kinds = TRAJECTORY_NAMES if parts and parts[-1] == "trajectory" else SLIP_NAMES
        tag = err.get("ctx", {}).get("tag")
        what = f"found {tag!r}" if kind == "union_tag_invalid" else "found no 'kind'"
        return f"{source}: {loc}.kind: expected one of {', '.join(kinds)}; {what}"
    if kind == "missing":
        return f"{source}: {loc}: required key is missing"
    message = err["msg"]
    if message.startswith("Value error, @"):  # the validator names a key below loc itself
        return f"{source}: {loc}.{message.removeprefix('Value error, @')}"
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
        if out and out[-1] in CONTROLLER_NAMES and text in _PARAM_TAGS:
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


def load_config(path: Path | str, overrides: Overrides | None = None) -> Config:
    """Read, override and validate a config file (see :func:`slipbench.load_config`)."""
    path = Path(path)
    data = apply_overrides(read_yaml(path), overrides)
    return parse_config(data, source=str(path))


def canonical_sha256(payload: Any) -> str:
    """SHA-256 of the canonical JSON of ``payload`` (sorted keys, no blanks): the one hashing
    routine behind the config hash and the sweep's cache keys."""
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def config_sha256(config: Config) -> str:
    """SHA-256 of the canonical JSON of the design-relevant config (robot, T_m, design)."""
    return canonical_sha256(config.design_dict())


def dump_yaml(config: Config) -> str:
    """The validated config as YAML (what the artefact stores as ``config_yaml``)."""
    return yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False, default_flow_style=None)
