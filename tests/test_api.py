"""The public API: its documented examples run, it agrees with the CLI, work is done once, and
the registries, the config and the CLI name the same controllers."""

from __future__ import annotations

import ast
import csv
import doctest
import re
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

import slipbench
import slipbench.api
from slipbench.cli import main
from slipbench.closedloop.controllers import registry
from slipbench.config import Config
from slipbench.design import certificate, law, spec
from slipbench.design.model import wheel_speeds
from slipbench.errors import UsageError
from slipbench.experiments import requests
from slipbench.report.styles import STYLES

from .conftest import ROOT


def test_every_public_name_resolves_and_is_documented():
    for name in slipbench.__all__:
        obj = getattr(slipbench, name)
        assert obj.__doc__, name
    for name in ("load_config", "synthesize", "load_gains", "compare", "simulate", "sweep"):
        assert "Examples" in getattr(slipbench, name).__doc__, name


def _elsewhere_doctests() -> list[doctest.DocTest]:
    """The examples of the API's names defined in the modules that own them (the façade
    imports them; ``doctest.testmod(slipbench.api)`` finds only its own)."""
    finder, tests = doctest.DocTestFinder(), []
    for name in slipbench.api.__all__:
        obj = getattr(slipbench.api, name)
        owner = getattr(obj, "__module__", None)
        if owner in (None, "slipbench.api") or not callable(obj):
            continue
        module = sys.modules[owner]
        tests += finder.find(obj, f"slipbench.api.{name}", module=module, globs=vars(module))
    return [t for t in tests if t.examples]


@pytest.mark.slow
@pytest.mark.parametrize("module", [slipbench.api, law, requests], ids=["api", "law", "requests"])
def test_docstring_examples_run(workdir, module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS, verbose=False)
    attempted, failed = result.attempted, result.failed
    if module is slipbench.api:
        runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS, verbose=False)
        for test in _elsewhere_doctests():
            runner.run(test)
        attempted, failed = attempted + runner.tries, failed + runner.failures
    assert attempted >= (10 if module is slipbench.api else 2)
    assert failed == 0


def readme_api_snippet() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Python API", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.mark.slow
def test_the_readme_python_api_snippet_runs(workdir):
    code = readme_api_snippet()
    assert len(code.strip().splitlines()) <= 10
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert (workdir / "out" / "api" / "metrics.csv").exists()
    assert (workdir / "artifacts" / "my.h5").exists()


@pytest.mark.slow
def test_api_and_cli_give_the_same_numbers(workdir, capsys):
    args = ["--runs", "3", "--seed", "7", "--controllers", "canudas,adaptive", "--no-plots"]
    assert main(["compare", "configs/paper.yaml", *args, "--out", "cli"]) == 0
    capsys.readouterr()
    res = slipbench.compare("configs/paper.yaml", runs=3, seed=7, controllers="canudas,adaptive")
    with open(workdir / "cli" / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(res.metrics)
    for row, api in zip(rows, res.metrics, strict=True):
        assert (row["controller"], row["metric"]) == (api.controller, api.metric)
        if row["metric"] != "step_time_us":  # a wall-clock timing
            assert float(row["mean"]) == pytest.approx(api.mean, rel=1e-9, nan_ok=True)
    res.write(workdir / "api", plots=False)
    assert (workdir / "api" / "metrics.md").exists()
    per_run = (workdir / "api" / "per_run.csv").read_text().splitlines()
    assert len(per_run) == len((workdir / "cli" / "per_run.csv").read_text().splitlines())


def _count(monkeypatch, owner, name):
    calls = []
    real = getattr(owner, name)

    def spy(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(owner, name, spy)
    return calls


@pytest.mark.slow
def test_one_compare_builds_the_spec_once_and_certifies_once_per_solve(
    workdir, monkeypatch, no_solve_memo
):
    specs = []
    real_from_config = spec.DesignSpec.from_config.__func__

    def from_config(cls, config):
        specs.append(1)
        return real_from_config(cls, config)

    monkeypatch.setattr(spec.DesignSpec, "from_config", classmethod(from_config))
    certs = _count(monkeypatch, certificate, "certify")
    import slipbench.design.gains as gains_module
    import slipbench.design.synthesis as synthesis

    certs_art = _count(monkeypatch, gains_module, "certify")
    certs_syn = _count(monkeypatch, synthesis, "certify")
    slipbench.compare("configs/paper.yaml", runs=1, controllers=["canudas"])  # solves first
    assert len(specs) == 1
    assert len(certs) + len(certs_art) + len(certs_syn) == 1  # the solve's; no re-check
    specs.clear(), certs_art.clear(), certs_syn.clear()
    slipbench.compare("configs/paper.yaml", runs=1, controllers=["canudas"])  # reuses the file
    assert len(specs) == 1
    assert len(certs_art) == 1  # the re-check on load
    assert len(certs_syn) == 0


def test_registry_config_and_cli_agree():
    names = registry.names()
    assert names == tuple(Config.model_fields["controllers"].annotation.model_fields)
    assert set(names) == set(
        slipbench.load_config(ROOT / "configs" / "paper.yaml").controllers.enabled()
    )
    for e in registry.entries():
        assert e.summary
    assert set(STYLES) == set(names)  # every registered controller has its designed style


def test_cli_help_lists_every_registered_controller(capsys):
    assert main(["compare", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    for name in registry.names():
        assert name in out


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"slipbench {slipbench.__version__}"


def test_law_matches_the_formula_inside_gamma_and_flags_outside(paper_gains):
    deployed = paper_gains.law()
    rng = np.random.default_rng(3)
    g = rng.uniform(paper_gains.vertices[0], paper_gains.vertices[-1], (200, 4))
    e = rng.normal(0, 0.05, (200, 3))
    wheels, flags = deployed.with_flags(e, g[:, :2], g[:, 2:])
    K = deployed.gain(g)
    u = np.einsum("nij,nj->ni", K, e)
    expected = np.clip(wheel_speeds(u, g[:, :2], g[:, 2:], paper_gains.spec.wheel_base), 0, 2.5)
    assert_allclose(wheels, expected, rtol=0, atol=1e-12)
    assert set(np.unique(flags)) <= {0, law.FLAG_SATURATED}
    outside = g.copy()
    outside[:, 2] = 0.5  # slip estimate above the design range
    _, f2 = deployed.with_flags(e, outside[:, :2], outside[:, 2:])
    assert np.all(f2 & law.FLAG_CLAMPED)
    w3, f3 = deployed.with_flags([np.nan, 0, 0], [1.0, 1.0], [0.2, 0.2])
    assert f3.tolist() == [law.FLAG_NONFINITE]
    assert w3.tolist() == [[0.0, 0.0]]


def test_a_compare_in_chunks_gives_the_same_metrics_and_keeps_the_first_traces(
    workdir, monkeypatch
):
    import slipbench.experiments.compare as cmp

    cfg = slipbench.load_config("configs/paper.yaml", {"trajectory.duration": 10.0})
    whole = slipbench.compare(cfg, runs=20, controllers=["canudas", "adaptive"])
    monkeypatch.setattr(cmp, "CHUNK_RUNS", 7)
    chunked = slipbench.compare(cfg, runs=20, controllers=["canudas", "adaptive"])
    for a, b in zip(whole.metrics, chunked.metrics, strict=True):
        assert a[:2] == b[:2]
        if a.metric != "step_time_us":
            assert a[2:] == pytest.approx(b[2:], rel=1e-12, nan_ok=True)
    assert chunked.traces["adaptive"].runs == 7  # the figures' runs
    np.testing.assert_array_equal(
        chunked.traces["adaptive"].e_true, whole.traces["adaptive"].e_true[:, :7]
    )
    # the figures' bands are streamed over all 20 runs, not taken from the first chunk
    binned, exact = chunked.bands["adaptive"], whole.bands["adaptive"]
    assert (binned.runs, binned.method, exact.runs, exact.method) == (20, "binned", 20, "exact")
    err = np.abs(binned.med["e_y"] - exact.med["e_y"])
    assert (err <= binned.resolution["e_y"]).all()


def test_compare_checks_every_argument_before_it_solves_or_writes(workdir, monkeypatch):
    import slipbench.experiments.obtain as obtain

    def no_solve(prep, **kwargs):
        raise AssertionError("solved before the arguments were checked")

    monkeypatch.setattr(obtain, "solve", no_solve)
    with pytest.raises(UsageError, match="chunk must be >= 1, found 0"):
        slipbench.compare("configs/paper.yaml", runs=2, controllers=["canudas"], chunk=0)
    with pytest.raises(UsageError, match="runs must be >= 1"):
        slipbench.compare("configs/paper.yaml", runs=0, controllers=["canudas"])
    assert not (workdir / "artifacts").exists()


def test_sweep_refuses_zero_runs_as_compare_does(workdir, monkeypatch):
    import slipbench.experiments.sweep as executor

    def no_run(*args, **kwargs):
        raise AssertionError("the sweep ran with runs=0")

    monkeypatch.setattr(executor, "run_sweep", no_run)
    grid = {"design.R": [[5, 5]]}
    for runs, seed, words in (
        (0, None, "runs must be >= 1"),
        (-1, None, "runs must be >= 1"),
        (2, -1, r"seed: expected an integer in \[0, 2\^64\); found -1"),
    ):
        with pytest.raises(UsageError, match=words):
            slipbench.sweep(
                "configs/paper.yaml", grid, compare=True, runs=runs, seed=seed, scheduler="none"
            )
    assert sorted(p.name for p in workdir.iterdir()) == ["configs"]


#: What cli/ may import from the package: the API, the errors, the io helpers, itself.
CLI_MAY_IMPORT = ("slipbench", "slipbench.api", "slipbench.errors", "slipbench.io")


def test_the_cli_imports_only_the_public_api():
    for path in sorted((ROOT / "slipbench" / "cli").glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                modules = [(a.name, ()) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                modules = [(node.module, tuple(a.name for a in node.names))]
            elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
                if node.value.id == "api":  # the CLI calls public names only
                    assert not node.attr.startswith("_"), (path.name, node.attr)
                    assert node.attr in slipbench.api.__all__, (path.name, node.attr)
                continue
            else:
                continue
            for module, names in modules:
                if not module.startswith("slipbench") or module.startswith("slipbench.cli"):
                    continue
                assert module in CLI_MAY_IMPORT, (path.name, module)
                if module == "slipbench.api":
                    assert all(n in slipbench.api.__all__ for n in names), (path.name, names)


def test_prepare_validates_once_and_is_passed_on_as_it_is():
    prep = slipbench.prepare(ROOT / "configs" / "paper.yaml", "canudas, adaptive")
    assert list(prep.controllers) == ["canudas", "adaptive"]
    assert prep.source == str(ROOT / "configs" / "paper.yaml")
    assert prep.scenario.steps == 600
    assert slipbench.prepare(prep) is prep
    with pytest.raises(UsageError, match="chosen when the experiment is prepared"):
        slipbench.prepare(prep, ["canudas"])
    with pytest.raises(UsageError, match="unknown controller 'pid'"):
        slipbench.prepare(prep.config, ["pid"])
    assert slipbench.prepare(prep.config, closed_loop=False).scenario is None
