"""The API reference covers the public API: docs/api/index.rst lists every public name, and
every public name and public member has a docstring (numpydoc's GL08 fails the docs build on
a missing one too; this test says which without building)."""

from __future__ import annotations

import dataclasses
import inspect
import re

import slipbench
import slipbench.api

from ..conftest import ROOT

INDEX = ROOT / "docs" / "api" / "index.rst"


def _listed() -> dict[str, list[str]]:
    """Module -> the names of its autosummary block in docs/api/index.rst."""
    out: dict[str, list[str]] = {}
    module = None
    lines = INDEX.read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        if m := re.match(r"\.\. module:: (\S+)", line):
            module = m.group(1)
        if line.startswith(".. autosummary::"):
            names = out.setdefault(module, [])
            for entry in lines[i + 1 :]:
                if entry and not entry.startswith(" "):
                    break
                entry = entry.strip()
                if entry and not entry.startswith(":"):
                    names.append(entry)
    return out


def test_the_api_index_lists_every_public_name_once():
    listed = _listed()
    assert listed["slipbench"] == [n for n in slipbench.__all__ if n != "__version__"]
    assert sorted(listed["slipbench.api"]) == sorted(slipbench.api.__all__)


def _public_members(cls: type) -> list[str]:
    fields = {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else set()
    fields |= set(getattr(cls, "model_fields", {}))
    out = []
    for name, value in vars(cls).items():
        if name.startswith("_") or name in fields or name.startswith("model_"):
            continue
        if inspect.isfunction(value) or isinstance(value, property | classmethod | staticmethod):
            out.append(name)
    return out


def _undocumented() -> list[str]:
    missing = []
    objects = {f"slipbench.{n}": getattr(slipbench, n) for n in slipbench.__all__[1:]}
    objects |= {
        f"slipbench.api.{n}": getattr(slipbench.api, n)
        for n in slipbench.api.__all__
        if inspect.isclass(getattr(slipbench.api, n)) or callable(getattr(slipbench.api, n))
    }
    for name, obj in objects.items():
        if not inspect.getdoc(obj):
            missing.append(name)
        if inspect.isclass(obj):
            for member in _public_members(obj):
                if not inspect.getdoc(getattr(obj, member)):
                    missing.append(f"{name}.{member}")
    return missing


def test_every_public_name_and_member_has_a_docstring():
    assert not _undocumented()


def test_the_docstring_check_catches_a_missing_one(monkeypatch):
    def bare():
        pass

    class Bare:
        """Documented."""

        @property
        def value(self):
            return 1

    before = set(_undocumented())
    monkeypatch.setattr(slipbench.api, "__all__", [*slipbench.api.__all__, "bare", "Bare"])
    monkeypatch.setattr(slipbench.api, "bare", bare, raising=False)
    monkeypatch.setattr(slipbench.api, "Bare", Bare, raising=False)
    assert set(_undocumented()) - before == {"slipbench.api.bare", "slipbench.api.Bare.value"}
