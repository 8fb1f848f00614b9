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
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from slipbench.closedloop.controllers import registry
from slipbench.config.schema import CONTROLLER_NAMES, SLIP_NAMES, TRAJECTORY_NAMES, Config
from slipbench.errors import ConfigError
from slipbench.io import QUOTE_LIMIT, quote, require_file

__all__ = [
    "Overrides",
    "apply_overrides",
    "canonical_sha256",
    "config_sha256",
    "dump_yaml",
    "format_validation_error",
    "load_config",
    "load_yaml",
    "parse_config",
    "quote",
    "read_yaml",
    "yaml_mapping",
]

#: ``{"design.slip.1": 0.25}`` (values as Python objects), or ``["design.slip.1=0.25"]`` (the
#: ``--set`` form: values parsed as YAML).
Overrides = Mapping[str, Any] | Iterable[str]

_UNION_TAGS = set(TRAJECTORY_NAMES) | set(SLIP_NAMES)
_PARAM_TAGS = {e.params.__name__ for e in registry.entries()}


#: The most nodes a YAML document may hold once its aliases are expanded: a config has a few
#: hundred, a grid file a few thousand; an alias bomb ("billion laughs") has 10^9.
MAX_YAML_NODES = 100_000

_MERGE_TAG = "tag:yaml.org,2002:merge"


class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe YAML loader that rejects duplicate keys instead of keeping the last one, accepts
    merge keys (``<<: *defaults``), and reads YAML 1.2 floats without a dot (``1e-3``)."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False):
    seen: set[Any] = set()
    for key_node, _ in node.value:
        if key_node.tag == _MERGE_TAG:  # merged keys may be overridden: not duplicates
            continue
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            mark = key_node.start_mark
            msg = f"duplicate key {quote(key)} at line {mark.line + 1}"
            raise yaml.constructor.ConstructorError(None, None, msg, mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)  # flattens the merge keys first


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
# YAML 1.1 (PyYAML) needs a dot in a float; YAML 1.2 reads 1e-3, 1E+5 and 1e308 as numbers.
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _expanded_size(root: yaml.Node, bound: int) -> int:
    """The number of nodes of ``root`` with every alias expanded, counted up to ``bound``
    (iteratively, each shared node's size computed once)."""
    sizes: dict[int, int] = {}
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        if id(node) in sizes:
            continue
        children = _children(node)
        if not done:
            stack.append((node, True))
            stack.extend((c, False) for c in children if id(c) not in sizes)
            continue
        sizes[id(node)] = min(1 + sum(sizes[id(c)] for c in children), bound + 1)
    return sizes[id(root)]


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def load_yaml(text: str) -> Any:
    """Parse one YAML document with the safe loader of this module; a document whose aliases
    expand to more than :data:`MAX_YAML_NODES` nodes is refused before it is built.

    Raises
    ------
    yaml.YAMLError
        Malformed, a duplicate key, or too large once expanded.
    """
    loader = _UniqueKeyLoader(text.removeprefix("\ufeff"))
    try:
        try:
            node = loader.get_single_node()
        except RecursionError:
            msg = "nested too deeply"
            raise yaml.YAMLError(msg) from None
        if node is None:
            return None
        if _expanded_size(node, MAX_YAML_NODES) > MAX_YAML_NODES:
            msg = (
                f"aliases expand to more than {MAX_YAML_NODES} nodes (an alias bomb?); "
                "write the values out"
            )
            raise yaml.YAMLError(msg)
        return loader.construct_document(node)
    finally:
        loader.dispose()


def yaml_mapping(text: str, source: str) -> dict[str, Any]:
    """Parse YAML text that must hold a mapping; every failure is a one-line ConfigError."""
    try:
        data = load_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        msg = f"{source}: malformed YAML{where}: {problem[:QUOTE_LIMIT]}"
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
    """Make a recorded trajectory's ``trajectory.path`` and a MuJoCo model file's
    ``simulation.mujoco.model`` relative to the config file's folder (a path given by
    ``--set`` later stays relative to the working directory)."""
    import os

    def anchored(p: str) -> str:
        return p if os.path.isabs(p) else os.path.normpath(str(base / p))

    traj = data.get("trajectory")
    if isinstance(traj, dict) and isinstance(traj.get("path"), str):
        data = {**data, "trajectory": {**traj, "path": anchored(traj["path"])}}
    sim = data.get("simulation")
    mj = sim.get("mujoco") if isinstance(sim, dict) else None
    if isinstance(mj, dict) and isinstance(mj.get("model"), str):
        mj = {**mj, "model": anchored(mj["model"])}
        data = {**data, "simulation": {**sim, "mujoco": mj}}
    return data


def _parse_override(item: str) -> tuple[list[str], Any]:
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key:
        msg = f"--set {quote(item)}: expected dotted.key=value"
        raise ConfigError(msg)
    try:
        value = load_yaml(raw)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        msg = f"--set {key[:QUOTE_LIMIT]}: value {quote(raw)} is not valid YAML: "
        msg += problem[:QUOTE_LIMIT]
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
