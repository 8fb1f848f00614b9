"""Advice in config terms: every suggestion of a failing design makes it certify when applied."""

from __future__ import annotations

import json
import time

import pytest

import slipbench.api as api
from slipbench.cli import main
from slipbench.config import load_config
from slipbench.studies import advice
from slipbench.studies.advice import Suggestion, _roundest, _Search

from ..conftest import PAPER_YAML

#: The robots of issue 19 on the paper's config.
_DATASHEET = ["robot.wheel_base=0.43", "robot.max_wheel_speed=2.0", "sample_time=0.02"]
_SMALL = ["robot.wheel_base=0.235", "robot.max_wheel_speed=0.306", "sample_time=0.05"]

#: (id, config, --set items, status): failing designs whose suggestions are applied.
FAILING = [
    ("eta-bar-refused", "configs/paper.yaml", ["design.slip.1=0.45"], "refused"),
    ("infeasible", "configs/paper.yaml", ["design.slip.1=0.35"], "infeasible"),
    ("issue-19-datasheet-robot", "configs/paper.yaml", _DATASHEET, "refused"),
    ("issue-19-small-robot", "configs/paper.yaml", _SMALL, "refused"),
    (
        "burger-faster-reference",
        "configs/robots/turtlebot3_burger.yaml",
        ["design.wheel_speed_ref.1=0.2"],
        "refused",
    ),
]


def _sets(items):
    return [x for item in items for x in ("--set", item)]


@pytest.mark.slow
@pytest.mark.parametrize(("case", "config", "sets", "status"), FAILING, ids=[c[0] for c in FAILING])
def test_each_printed_suggestion_certifies_when_applied_with_the_cli(
    workdir, capsys, record_property, case, config, sets, status
):
    t0 = time.perf_counter()
    rc = main(["synth", config, "--out", "x.h5", "--json", *_sets(sets)])
    advice_s = time.perf_counter() - t0
    body = json.loads(capsys.readouterr().out)
    assert rc == 3
    assert body["status"] == status
    assert body["reason"]
    assert body["mu"] is None
    assert body["suggestions"], body
    assert not (workdir / "x.h5").exists()
    for suggestion in body["suggestions"]:
        assert suggestion["why"]
        assert suggestion["set"] == " --set ".join(suggestion["sets"])
        # applied as a user would, with synth's own solve, in this process (not a new
        # interpreter per suggestion); the advice checked its suggestion with diagnose=False,
        # synth solves with diagnose=True, so the test's solve memo cannot hand synth the
        # advice's own answer
        argv = ["synth", config, "--out", "y.h5", "--force"]
        argv += [*_sets(sets), *_sets(suggestion["sets"]), "--json", "--no-advice"]
        rc = main(argv)
        out, err = capsys.readouterr()
        applied = json.loads(out)
        assert rc == 0, (suggestion, err)
        assert applied["status"] == "certified", suggestion
        assert applied["mu"] == pytest.approx(suggestion["mu"], rel=1e-6)
    record_property("advice_s", round(advice_s, 1))  # in --junitxml


@pytest.mark.slow
def test_the_text_output_lists_the_suggestions_after_the_reason(workdir, capsys):
    rc = main(["synth", "configs/paper.yaml", "--out", "x.h5", "--set", "design.slip.1=0.45"])
    out, err = capsys.readouterr()
    assert rc == 3
    lines = out.splitlines()
    assert lines[0].startswith("paper: refused: eta_bar = ")
    assert "config changes makes it certify" in lines[1]
    assert any(line.strip().startswith("--set design.slip.1=") for line in lines[2:])
    assert err.count("\n") == 1


def test_a_certified_design_as_json(workdir, capsys):
    assert main(["synth", "configs/paper.yaml", "--json"]) == 0
    body = json.loads(capsys.readouterr().out)
    assert body["status"] == "certified"
    assert body["mu"] == pytest.approx(147.674, rel=1e-5)
    assert body["certificate"]["passed"] is True
    assert body["suggestions"] == []
    assert body["attempts"][0].startswith("delta form, clarabel")
    assert (body["solver"], body["rung"]) == ("clarabel", len(body["attempts"]))


def test_a_refusal_gets_advice_through_the_api():
    """api.advise must not build the spec of a refused design (it raised the refusal again)."""
    cfg = load_config(PAPER_YAML, ["design.slip.1=0.45"])
    calls = []
    original = advice.advise
    try:
        advice.advise = lambda c, **kw: calls.append(c) or ()
        assert api.advise(cfg) == ()
    finally:
        advice.advise = original
    assert calls == [cfg]


@pytest.mark.parametrize(
    ("a", "b", "expected"),
    [
        (2.36, 2.43, 2.4),
        (0.1975, 0.195, 0.195),
        (0.27, 0.34, 0.3),
        (0.121, 0.1245, 0.124),
        (1.0, 1.0, 1.0),
        (0.0461, 0.0497, 0.049),
    ],
)
def test_the_roundest_value_in_an_interval(a, b, expected):
    assert _roundest(a, b) == pytest.approx(expected)
    assert min(a, b) - 1e-12 <= _roundest(a, b) <= max(a, b) + 1e-12


def _fake_search(monkeypatch, edge, certifies):
    """A search on the paper config whose probe says "solvable" beyond ``edge`` (slip.1 below
    it) and whose check certifies what ``certifies(value)`` says; records the checks."""
    cfg = load_config(PAPER_YAML)
    search = _Search(cfg, budget_s=60.0, steps=12)
    checked = []

    def value(sets):
        return float(sets[-1].split("=")[1])

    monkeypatch.setattr(search, "probe", lambda sets: value(sets) <= edge)

    def check(sets):
        checked.append(value(sets))
        return 1.0 if certifies(value(sets)) else None

    monkeypatch.setattr(search, "check", check)
    return search, checked


def test_the_suggestion_is_a_round_value_with_margin_never_the_edge(monkeypatch):
    """slip.1 from the eta_bar boundary 0.25 down to 0.1, solvable below 0.2: the edge is ~0.2,
    a tenth of the way on is ~0.19, and the roundest value between is 0.19."""
    search, checked = _fake_search(monkeypatch, edge=0.2, certifies=lambda v: True)
    s = search.relax(advice.RELAXATIONS[0])
    assert checked == [0.19]
    assert s.sets == ("design.slip.1=0.19",)
    assert "0.3 -> 0.19 certifies" in s.why


def test_when_the_margin_value_fails_a_value_further_in_is_checked(monkeypatch):
    search, checked = _fake_search(monkeypatch, edge=0.2, certifies=lambda v: v < 0.16)
    s = search.relax(advice.RELAXATIONS[0])
    assert checked == [0.19, 0.17, 0.15]  # 1/10, 3/10, 6/10 of the way from the edge to 0.1
    assert s.sets == ("design.slip.1=0.15",)


def test_two_key_suggestions_are_one_set_per_key():
    s = Suggestion(("design.wheel_speed_ref=[0.05,0.19]", "sample_time=0.02"), "why", 1.0, 2.0)
    assert s.set == "design.wheel_speed_ref=[0.05,0.19] --set sample_time=0.02"
    assert s.args() == ["--set", s.sets[0], "--set", s.sets[1]]
    assert s.to_json()["sets"] == list(s.sets)


def test_nothing_found_is_one_line_naming_init_with_the_robots_numbers(
    workdir, capsys, monkeypatch
):
    monkeypatch.setattr(api, "advise", lambda cfg: ())
    argv = ["synth", "configs/paper.yaml", "--out", "x.h5", *_sets(_SMALL)]
    assert main(argv) == 3
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2
    assert out[1].startswith("No change of one key, of a whole vector or of two keys certifies")
    assert (
        "`slipbench init --out my.yaml --wheel-base 0.235 --max-wheel-speed 0.306 "
        "--sample-time 0.05`" in out[1]
    )
    assert main([*argv, "--json"]) == 3
    body = json.loads(capsys.readouterr().out)
    assert body["suggestions"] == []
    assert "slipbench init --out my.yaml --wheel-base 0.235" in body["hint"]
