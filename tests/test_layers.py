"""The layer rule of docs/architecture.md, read from every import of the package (lazy ones too).

Each package imports only its own modules and the layers below it; the two imports that run
back up are the ones the architecture names and justifies.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "slipbench"

#: Bottom first; a layer may import itself (its own package) and the layers below it.  The
#: packages of one layer do not import each other.
LAYERS = (
    ("errors", "fields", "_alloc", "io", "__init__"),
    ("design",),
    ("closedloop",),
    ("config", "export", "bags"),
    ("report",),
    ("experiments",),
    ("studies",),
    ("upkeep",),
    ("api",),
    ("cli",),
    ("_entry",),
    ("__main__",),
)

#: The imports that run back up (docs/architecture.md says why): the checking reader of a gain
#: artefact re-validates its stored config with the one config model; the ``rosbag`` trajectory
#: kind reads its reference with the bag reader.
BACK_UP = {("design/gains.py", "config"), ("closedloop/trajectories.py", "bags")}

_LEVEL = {name: i for i, layer in enumerate(LAYERS) for name in layer}
_BOTTOM = {"errors", "fields", "_alloc", "io", "__init__"}


def _room(module: str) -> str:
    """The layer name of a dotted module (``slipbench`` itself and its ``__version__``: the
    package's face, at the bottom)."""
    parts = module.split(".")
    return "__init__" if len(parts) == 1 or parts[1] == "__version__" else parts[1]


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "slipbench":
                names.update(f"slipbench.{a.name}" for a in node.names)
            else:
                names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return {n for n in names if n.split(".")[0] == "slipbench"}


def violations(package: Path = PACKAGE) -> list[str]:
    """Every import of ``package`` that breaks the rule, as ``file -> module``."""
    bad = []
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package).as_posix()
        room = rel.split("/")[0].removesuffix(".py")
        for module in _imports(path):
            target = _room(module)
            if target == room or (room in _BOTTOM and target in _BOTTOM):
                continue
            if (rel, target) in BACK_UP:
                continue
            if _LEVEL[target] >= _LEVEL[room]:
                bad.append(f"{rel} -> {module}")
    return bad


def test_every_package_has_its_layer():
    rooms = {p.name.removesuffix(".py") for p in PACKAGE.iterdir() if p.suffix == ".py"}
    rooms |= {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert rooms == set(_LEVEL)


def test_each_package_imports_only_the_layers_below_it():
    assert violations() == []


def test_the_imports_that_run_back_up_are_still_there():
    """A justified exception that the code no longer needs leaves the list (and the docs)."""
    for rel, target in BACK_UP:
        assert target in {_room(m) for m in _imports(PACKAGE / rel)}, (rel, target)


def test_the_pipeline_imports_no_study_and_no_upkeep_tool():
    """The rule read for the three rooms of the old experiments/: what a study or an upkeep
    tool adds never leaks into the run pipeline."""
    for path in (PACKAGE / "experiments").rglob("*.py"):
        assert not {m for m in _imports(path) if _room(m) in ("studies", "upkeep")}, path.name


@pytest.mark.parametrize(
    ("where", "source", "found"),
    [
        ("experiments/x.py", "from slipbench.studies import tuning\n", "slipbench.studies"),
        ("report/x.py", "def f():\n    import slipbench.experiments.sweep\n", "experiments"),
        ("config/x.py", "from slipbench.export.c import write_c\n", "slipbench.export.c"),
    ],
)
def test_the_check_sees_an_upward_a_lazy_and_a_sideways_import(tmp_path, where, source, found):
    package = tmp_path / "slipbench"
    (package / where).parent.mkdir(parents=True)
    (package / where).write_text(source, encoding="utf-8")
    (bad,) = violations(package)
    assert bad.startswith(where)
    assert found in bad
