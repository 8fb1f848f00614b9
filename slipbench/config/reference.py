"""The configuration reference, generated from the pydantic schema (no key typed twice).

:func:`rows` walks a config model (by default :class:`~slipbench.Config`) through its
``model_fields``: every leaf key becomes one :class:`Row` with its dotted name, type (with the
constraints of the field: bounds, lengths, patterns), default and description (units are in
the descriptions).  Nested models are walked into; the members of a tagged union
(``trajectory``, ``simulation.slip``) are walked one by one, each row naming the ``kind`` it
belongs to.  :func:`groups` gathers the rows per section and :func:`markdown` renders them as
Markdown tables; the docs' ``config-reference`` directive renders the same rows.  Pure: no I/O.
"""

from __future__ import annotations

import inspect
import re
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from slipbench.io import json_text

__all__ = ["REQUIRED", "Group", "Row", "groups", "markdown", "rows"]

#: What :attr:`Row.default` says for a key without a default.
REQUIRED = "required"

_BOUNDS = (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))
_SCALARS = {float: "number", int: "integer", str: "string", bool: "boolean"}


@dataclass(frozen=True)
class Row:
    """One leaf key of the config.

    Attributes
    ----------
    key : str
        The dotted name, e.g. ``simulation.noise.position_std``.
    section : str
        The dotted name of the section the key is in (``""`` at the top level), with the
        union member when there is one: ``trajectory (kind: circle)``.
    variant : str or None
        The ``kind`` of the tagged-union member the key belongs to, None outside unions.
    type : str
        The accepted values, with the field's constraints (``number, > 0``).
    default : str
        The default as it would be written in YAML, or :data:`REQUIRED`.
    value : object
        The default itself (``PydanticUndefined`` when required).
    description : str
        The field's description (units in brackets).
    """

    key: str
    section: str
    variant: str | None
    type: str
    default: str
    value: Any
    description: str

    @property
    def required(self) -> bool:
        """Whether the key has no default."""
        return self.value is PydanticUndefined


@dataclass(frozen=True)
class Group:
    """The keys of one section: its dotted ``title``, what it is (``doc``) and its ``rows``."""

    title: str
    doc: str
    rows: tuple[Row, ...]


def rows(model: type[BaseModel] | None = None) -> tuple[Row, ...]:
    """Every leaf key of ``model`` (default :class:`~slipbench.Config`), in schema order.

    Parameters
    ----------
    model : type of pydantic.BaseModel, optional
        The model to walk.

    Returns
    -------
    tuple of Row
        One row per leaf: a field whose type is not a model with fields (a model without
        fields, such as a controller without parameters, is a leaf: ``{}``).

    Examples
    --------
    >>> from slipbench.config.reference import rows
    >>> row = next(r for r in rows() if r.key == "simulation.runs")
    >>> row.type, row.default
    ('integer, >= 1', '20')
    """
    return tuple(r for g in groups(model) for r in g.rows)


def groups(model: type[BaseModel] | None = None) -> tuple[Group, ...]:
    """The rows of :func:`rows`, one :class:`Group` per section that has leaf keys.

    Parameters
    ----------
    model : type of pydantic.BaseModel, optional
        The model to walk (default :class:`~slipbench.Config`).

    Returns
    -------
    tuple of Group
        In the order the sections first appear in the schema.
    """
    if model is None:
        from slipbench.config.schema import Config

        model = Config
    out: list[Group] = []
    _walk(model, "", None, _doc(model), out)
    return tuple(g for g in out if g.rows)


def markdown(model: type[BaseModel] | None = None, *, level: int = 2) -> str:
    """The reference as Markdown: per section a heading, its description and a table.

    Parameters
    ----------
    model : type of pydantic.BaseModel, optional
        The model to walk (default :class:`~slipbench.Config`).
    level : int, optional
        The heading level of the sections.

    Returns
    -------
    str
        CommonMark text; the description text is escaped, keys and values are code.
    """
    parts = []
    for g in groups(model):
        parts.append(f"{'#' * level} {_code(g.title) if g.title else 'Top level'}\n")
        if g.doc:
            parts.append(_escape(g.doc) + "\n")
        parts.append("| key | type | default | description |\n|---|---|---|---|")
        for r in g.rows:
            parts.append(
                f"| {_code(r.key)} | {_escape(r.type)} | {_code(r.default)} | "
                f"{_escape(r.description)} |"
            )
        parts.append("")
    return "\n".join(parts)


# ------------------------------------------------------------------------------- the walk


def _walk(
    model: type[BaseModel], prefix: str, variant: str | None, doc: str, out: list[Group]
) -> None:
    title = prefix if variant is None else f"{prefix} (kind: {variant})"
    here: list[Row] = []
    index = len(out)
    out.append(Group(title, doc, ()))
    for name, field in model.model_fields.items():
        key = f"{prefix}.{name}" if prefix else name
        inner, _ = _strip_none(field.annotation)
        members = _union_models(inner)
        if members:
            disc = field.discriminator if isinstance(field.discriminator, str) else None
            default = field.get_default(call_default_factory=True, validated_data={})
            for member in members:
                tag = _tag(member, disc)
                note = f" The default when {key} is absent." if type(default) is member else ""
                _walk(member, key, tag, _doc(member) + note, out)
        elif _is_model(inner) and inner.model_fields:
            about = field.description or _doc(inner)
            _walk(inner, key, None, _join(about, _section_default(field, inner)), out)
        else:
            here.append(_row(key, title, variant, field))
    out[index] = Group(title, doc, tuple(here))


def _row(key: str, section: str, variant: str | None, field: FieldInfo) -> Row:
    value = field.get_default(call_default_factory=True, validated_data={})
    if isinstance(value, BaseModel):
        value = value.model_dump(mode="json")
    kind = _type(field.annotation)
    limits = _constraints(field.metadata)
    if limits:
        kind = f"{kind}, {limits}"
    default = REQUIRED if value is PydanticUndefined else _yaml(value)
    return Row(key, section, variant, kind, default, value, _clean(field.description or ""))


def _section_default(field: FieldInfo, model: type[BaseModel]) -> str:
    """What an absent section holds, when that is not simply its keys' own defaults."""
    value = field.get_default(call_default_factory=True, validated_data={})
    if not isinstance(value, model):
        return ""
    differ = []
    for name, sub in model.model_fields.items():
        own = sub.get_default(call_default_factory=True, validated_data={})
        now = getattr(value, name)
        if now != own:
            if isinstance(now, BaseModel) and now == type(now)():
                differ.append(f"{name} (with its defaults)")
            else:
                differ.append(f"{name}: {_yaml(_plain(now))}")
    return f"When the section is absent it holds {', '.join(differ)}." if differ else ""


def _join(*texts: str) -> str:
    return " ".join(t for t in texts if t)


def _is_model(tp: Any) -> bool:
    return inspect.isclass(tp) and issubclass(tp, BaseModel)


def _is_union(tp: Any) -> bool:
    return get_origin(tp) in (Union, types.UnionType)


def _strip_none(tp: Any) -> tuple[Any, bool]:
    """``X | None`` -> ``(X, True)``; anything else -> ``(tp, False)``."""
    if _is_union(tp):
        args = [a for a in get_args(tp) if a is not type(None)]
        if len(args) < len(get_args(tp)):
            return (args[0] if len(args) == 1 else Union[tuple(args)]), True  # noqa: UP007
    return tp, False


def _union_models(tp: Any) -> tuple[type[BaseModel], ...]:
    if get_origin(tp) is typing.Annotated:
        tp = get_args(tp)[0]
    if _is_union(tp):
        args = get_args(tp)
        if all(_is_model(a) for a in args):
            return args
    return ()


def _tag(member: type[BaseModel], disc: str | None) -> str:
    field = member.model_fields.get(disc or "kind")
    if field is not None and get_origin(field.annotation) is Literal:
        return "|".join(str(v) for v in get_args(field.annotation))
    return member.__name__


def _type(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is typing.Annotated:
        base, *meta = get_args(tp)
        extra = _constraints(m for f in meta for m in _meta(f))
        return f"{_type(base)} ({extra})" if extra else _type(base)
    if tp is type(None):
        return "none"
    if _is_union(tp):
        inner, nullable = _strip_none(tp)
        if nullable:
            return f"{_type(inner)} or none (absent)"
        return " or ".join(_type(a) for a in get_args(tp))
    if origin is Literal:
        values = ", ".join(str(v) for v in get_args(tp))
        return f"one of: {values}" if len(get_args(tp)) > 1 else values
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {_type(args[0])}"
        items = [_type(a) for a in args]
        rows_ = [get_args(a) for a in args]
        square = all(
            get_origin(a) is tuple and len(r) == len(args) for a, r in zip(args, rows_, strict=True)
        )
        if len(set(items)) == 1 and square:
            return f"{len(args)}x{len(args)} matrix of {_type(rows_[0][0])}s"
        return "[" + ", ".join(items) + "]"
    if origin in (dict, Mapping):
        k, v = get_args(tp)
        return f"mapping of {_type(k)} to {_type(v)}"
    if origin in (list,):
        return f"list of {_type(get_args(tp)[0])}"
    if _is_model(tp):
        return "mapping (no keys: {})" if not tp.model_fields else "mapping"
    if tp in _SCALARS:
        return _SCALARS[tp]
    return getattr(tp, "__name__", str(tp))


def _meta(item: Any) -> list[Any]:
    return list(item.metadata) if isinstance(item, FieldInfo) else [item]


def _constraints(metadata: Any) -> str:
    out = []
    for m in metadata:
        for attr, sign in _BOUNDS:
            v = getattr(m, attr, None)
            if v is not None:
                out.append(f"{sign} {v:g}" if isinstance(v, float) else f"{sign} {v}")
        if getattr(m, "min_length", None) is not None:
            n = m.min_length
            out.append(f"at least {n} character{'s' if n != 1 else ''}")
        if getattr(m, "max_length", None) is not None:
            out.append(f"at most {m.max_length} characters")
        if getattr(m, "pattern", None) is not None:
            out.append(f"matching {m.pattern}")
    return ", ".join(out)


def _yaml(value: Any) -> str:
    if value is None:
        return "none (absent)"
    if isinstance(value, str):
        return value
    return json_text(_plain(value))


def _plain(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _doc(model: type[BaseModel]) -> str:
    doc = model.__doc__ or ""
    if doc == (BaseModel.__doc__ or "") or model.__doc__ is None:
        return ""
    return _clean(inspect.cleandoc(doc).split("\n\n", 1)[0])


def _clean(text: str) -> str:
    return " ".join(text.split())


def _code(text: str) -> str:
    fence = "``" if "`" in text else "`"
    return f"{fence}{text}{fence}"


def _escape(text: str) -> str:
    return re.sub(r"([\\`*_\[\]<>|#])", r"\\\1", text)
