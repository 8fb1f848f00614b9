"""Advice in config terms: every suggestion of a failing design makes it certify."""

from __future__ import annotations

import json

import pytest

import slipbench
from slipbench.cli import main

FAILING = [
    ("eta-bar-refused", ["--set", "design.slip.1=0.45"], "refused"),
    ("infeasible", ["--set", "design.slip.1=0.35"], "infeasible"),
    (
        "shift-form-at-20-ms",
        ["--set", "sample_time=0.02", "--set", "design.formulation=shift"],
        "uncertified",
    ),
]


@pytest.mark.slow
@pytest.mark.parametrize(("case", "sets", "status"), FAILING, ids=[c[0] for c in FAILING])
def test_each_suggestion_makes_the_design_certify(workdir, capsys, case, sets, status):
    rc = main(["synth", "configs/paper.yaml", "--out", "x.h5", "--json", *sets])
    out = capsys.readouterr().out
    assert rc == 3
    body = json.loads(out)
    assert body["status"] == status
    assert body["reason"]
    assert body["mu"] is None
    assert body["suggestions"], body
    assert not (workdir / "x.h5").exists()
    base = [s for s in sets if s != "--set"]
    for suggestion in body["suggestions"]:
        key = suggestion["set"]
        gains = slipbench.synthesize(slipbench.load_config("configs/paper.yaml", [*base, key]))
        assert gains.certificate.passed, key
        assert suggestion["why"]


@pytest.mark.slow
def test_the_text_output_lists_the_suggestions_after_the_reason(workdir, capsys):
    rc = main(["synth", "configs/paper.yaml", "--out", "x.h5", "--set", "design.slip.1=0.45"])
    out, err = capsys.readouterr()
    assert rc == 3
    lines = out.splitlines()
    assert lines[0].startswith("paper: refused: eta_bar = ")
    assert "one-key changes makes it certify" in lines[1]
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
