"""The configuration reference is generated from the schema: every leaf key of the config,
walked here independently from ``Config.model_json_schema()``, appears exactly once with the
schema's default, and a key added to a model appears without anything else to edit."""

from __future__ import annotations

import json
from collections import Counter
from typing import Annotated, Literal

import pytest
from pydantic import Field, create_model

from slipbench.config.reference import REQUIRED, groups, markdown, rows
from slipbench.config.schema import Config
from slipbench.fields import Positive, StrictModel


def _schema_leaves(model) -> dict[tuple[str, str | None], dict]:
    """(dotted key, union kind) -> (the property's schema, required) of every leaf."""
    schema = model.model_json_schema()
    defs = schema.get("$defs", {})

    def resolve(node):
        while "$ref" in node:
            node = defs[node["$ref"].rsplit("/", 1)[-1]]
        return node

    out: dict[tuple[str, str | None], dict] = {}

    def walk(node, prefix, kind):
        required = set(node.get("required", ()))
        for name, prop in node.get("properties", {}).items():
            key, sub = prefix + name, resolve(prop)
            options = [resolve(o) for o in sub.get("oneOf", sub.get("anyOf", ()))]
            options = [o for o in options if o.get("type") != "null"]
            if len(options) > 1 and all("properties" in o for o in options):  # a tagged union
                for o in options:
                    walk(o, key + ".", o["properties"]["kind"]["const"])
                continue
            if len(options) == 1:  # X | None
                sub = options[0]
            if sub.get("type") == "object" and sub.get("properties"):
                walk(sub, key + ".", None)
            else:
                out[(key, kind)] = {**prop, "required": name in required}

    walk(schema, "", None)
    return out


def _json(value):
    return json.loads(json.dumps(value))


def test_every_leaf_of_the_schema_appears_once():
    leaves = _schema_leaves(Config)
    counts = Counter((r.key, r.variant) for r in rows())
    assert set(counts) == set(leaves)
    assert set(counts.values()) == {1}
    assert len(leaves) > 60  # the walk found the whole config, unions and controllers included


def test_every_default_shown_is_the_models_default():
    leaves = _schema_leaves(Config)
    checked = 0
    for r in rows():
        prop = leaves[(r.key, r.variant)]
        assert r.required == prop["required"], r.key
        assert (r.default == REQUIRED) == r.required, r.key
        if "default" in prop:
            assert _json(r.value) == prop["default"], r.key
            if prop["default"] is not None and not isinstance(prop["default"], str):
                assert json.loads(r.default) == prop["default"], r.key
            checked += 1
        assert r.description or r.key.endswith(".kind") or r.key.startswith("controllers."), r.key
    assert checked > 40


def test_some_rows_of_the_paper_schema():
    by_key = {(r.key, r.variant): r for r in rows()}
    runs = by_key[("simulation.runs", None)]
    assert (runs.type, runs.default) == ("integer, >= 1", "20")
    assert "[m]" in by_key[("robot.wheel_base", None)].description
    assert by_key[("robot.wheel_base", None)].default == REQUIRED
    assert by_key[("design.solver", None)].type == "one of: clarabel, cvxopt, scs"
    assert by_key[("design.Q", None)].type == "3x3 matrix of numbers"
    assert by_key[("trajectory.radius", "circle")].default == "2.0"
    assert by_key[("simulation.noise.slip_error_bound", None)].default == "none (absent)"
    substeps = by_key[("simulation.substeps", None)].type
    assert substeps == "integer (>= 1, <= 1000) or none (absent)"
    docs = {g.title: g.doc for g in groups()}
    assert "canudas (with its defaults)" in docs["controllers"]  # what an absent section holds
    assert "The default when trajectory is absent." in docs["trajectory (kind: paper)"]


class _Inner(StrictModel):
    """An inner section."""

    gain: Positive = Field(2.5, description="A gain [1/s].")


class _Outer(StrictModel):
    """A small config."""

    name: str = Field(description="Its name | with a pipe and <angle> brackets.")
    inner: _Inner = Field(default_factory=_Inner)
    mode: Literal["a", "b"] = Field("a", description="A mode.")
    limit: Annotated[int, Field(strict=True, ge=1, le=9)] | None = Field(
        None, description="A limit [-]."
    )


def test_a_small_model_and_a_field_added_to_it():
    got = {r.key: (r.type, r.default, r.description) for r in rows(_Outer)}
    assert got == {
        "name": ("string", REQUIRED, "Its name | with a pipe and <angle> brackets."),
        "inner.gain": ("number, > 0", "2.5", "A gain [1/s]."),
        "mode": ("one of: a, b", "a", "A mode."),
        "limit": ("integer (>= 1, <= 9) or none (absent)", "none (absent)", "A limit [-]."),
    }
    grown = create_model(
        "_Grown",
        __base__=_Outer,
        __doc__="Grown.",
        extra=(float, Field(1.0, ge=0, description="A new key [m].")),
    )
    row = next(r for r in rows(grown) if r.key == "extra")
    assert (row.type, row.default, row.description) == ("number, >= 0", "1.0", "A new key [m].")
    assert {r.key for r in rows(grown)} == {*got, "extra"}


def test_markdown_has_a_table_per_section_and_escapes_the_text():
    text = markdown(_Outer)
    assert "## Top level" in text
    assert "## `inner`" in text
    assert "| `inner.gain` | number, \\> 0 | `2.5` | A gain \\[1/s\\]. |" in text
    assert "Its name \\| with a pipe and \\<angle\\> brackets." in text
    assert markdown().count("| key | type | default | description |") == len(groups())


@pytest.mark.parametrize("model", [Config, _Outer])
def test_rows_are_frozen_and_the_walk_is_repeatable(model):
    assert rows(model) == rows(model)
    with pytest.raises(AttributeError):
        rows(model)[0].key = "x"


def test_the_docstring_example_runs():
    import doctest

    from slipbench.config import reference

    result = doctest.testmod(reference, verbose=False)
    assert result.attempted >= 2
    assert result.failed == 0
