"""slipbench margins: the scan-then-bisection search, the criterion, shared noise, the outputs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import slipbench
from slipbench.cli import main
from slipbench.config import load_config
from slipbench.errors import UsageError
from slipbench.experiments import margins as mg
from slipbench.experiments.requests import Executor, MonteCarlo
from slipbench.io import json_text

from ..conftest import PAPER_YAML

# ------------------------------------------------------------------ the search, synthetic


@pytest.mark.parametrize("edge", [0, 1, 2, 4, 6, 7, 12, 20, 33, 54])
def test_integer_margin_is_exact(edge):
    axis = mg.AXES["delay"]
    scan = axis.scan(0.1, 2.5, 600)
    calls = []

    def passes(d):
        calls.append(d)
        return d <= edge

    b = mg.find_margin(axis, scan, passes)
    assert (b.margin, b.first_fail, b.monotone) == (edge, edge + 1, True)
    assert all(float(c).is_integer() for c in calls)


def test_integer_margin_beyond_the_scan_is_a_lower_bound():
    axis = mg.AXES["delay"]
    scan = axis.scan(0.1, 2.5, 600)
    b = mg.find_margin(axis, scan, lambda d: True)
    assert (b.margin, b.first_fail, b.bounded) == (55, None, False)


def test_the_delay_scan_stays_below_the_run():
    assert max(mg.AXES["delay"].scan(0.1, 2.5, 30)) == 21


def test_failing_on_the_ideal_plant_has_no_margin():
    axis = mg.AXES["lag"]
    b = mg.find_margin(axis, axis.scan(0.1, 2.5, 600), lambda tau: False)
    assert (b.margin, b.first_fail) == (None, 0.0)


@pytest.mark.parametrize("edge", [0.0123, 0.37, 0.95, 1.7])
def test_real_margin_brackets_the_edge_to_a_64th_of_the_scan_step(edge):
    axis = mg.AXES["lag"]
    scan = axis.scan(0.1, 2.5, 600)
    b = mg.find_margin(axis, scan, lambda tau: tau <= edge)
    assert b.margin <= edge < b.first_fail
    i = next(k for k, v in enumerate(scan) if v > edge)
    assert b.first_fail - b.margin == pytest.approx((scan[i] - scan[i - 1]) / 2**mg.BISECT_STEPS)


def test_accel_margin_is_the_smallest_passing_limit_by_geometric_bisection():
    axis = mg.AXES["accel"]
    scan = axis.scan(0.1, 2.5, 600)
    assert scan[0] == pytest.approx(25.0)
    assert scan[1] == pytest.approx(12.5)
    edge = 0.3
    b = mg.find_margin(axis, scan, lambda a: a >= edge)
    assert b.first_fail < edge <= b.margin
    assert b.margin / b.first_fail == pytest.approx(2 ** (1 / 2**mg.BISECT_STEPS))


def test_a_pass_beyond_the_first_failure_is_flagged_not_monotone():
    axis = mg.AXES["wheel_base"]
    scan = axis.scan(0.1, 2.5, 600)
    b = mg.find_margin(axis, scan, lambda e: not (0.04 < e < 0.15))
    assert not b.monotone
    assert b.margin <= 0.04 < b.first_fail <= 0.05


def test_rounds_batch_every_search():
    axis = mg.AXES["delay"]
    scan = axis.scan(0.1, 2.5, 600)
    batches = []

    def evaluate(batch):
        batches.append(len(batch))
        return [v <= key for key, v in batch]

    out = mg.drive({k: mg.margin_search(axis, scan) for k in (4, 6, 40)}, evaluate)
    assert {k: b.margin for k, b in out.items()} == {4: 4, 6: 6, 40: 40}
    assert batches[0] == 3 * len(scan)
    assert all(n <= 3 for n in batches[1:])


def test_two_sided_axes_give_both_signs():
    (plus, minus) = mg.AXES["wheel_radius"].plants(0.1, None)
    assert plus.wheel_radius_error == (0.1, -0.1)
    assert minus.wheel_radius_error == (-0.1, 0.1)
    (p, m) = mg.AXES["wheel_base"].plants(0.2, None)
    assert (p.wheel_base_error, m.wheel_base_error) == (0.2, -0.2)
    assert len(mg.AXES["wheel_base"].plants(0.0, None)) == 1
    (lag,) = mg.AXES["lag"].plants(0.2, None)
    assert lag.substeps == 4  # PlantModel.of's default with lag
    (accel,) = mg.AXES["accel"].plants(25.0, 2)
    assert accel.max_wheel_accel == 25.0
    assert accel.substeps == 2


# ----------------------------------------------------------------------- the criterion


@pytest.mark.parametrize(
    ("text", "metric", "bound", "relative"),
    [
        ("rms_e_y<=2x", "rms_e_y", 2.0, True),
        (" max_abs_e_y <= 0.5 ", "max_abs_e_y", 0.5, False),
        ("rms_e_theta<=1.5e0x", "rms_e_theta", 1.5, True),
    ],
)
def test_criterion_grammar(text, metric, bound, relative):
    c = mg.parse_criterion(text)
    assert (c.metric, c.bound, c.relative) == (metric, bound, relative)
    assert mg.parse_criterion(c.text) == c
    assert c.limit(0.1) == pytest.approx(bound * 0.1 if relative else bound)


@pytest.mark.parametrize("text", ["rms_e_y", "rms_e_y<2x", "rms_e_y<=x", "rms<=2x", "<=2", "y<=-1"])
def test_bad_criteria_are_usage_errors(text):
    with pytest.raises(UsageError, match="--criterion"):
        mg.parse_criterion(text)


def test_axes_are_checked():
    assert mg.parse_axes(None) == tuple(mg.AXES)
    assert mg.parse_axes(" lag , delay ") == ("lag", "delay")
    for bad in ("lag,foo", "", "lag,lag"):
        with pytest.raises(UsageError, match="--axes"):
            mg.parse_axes(bad)


# ------------------------------------------------------------- on the closed loop (short)


@pytest.fixture(scope="module")
def short_prep():
    cfg = load_config(PAPER_YAML, {"trajectory.duration": 6.0})
    return slipbench.prepare(cfg, ["canudas", "adaptive"])


def test_every_controller_and_plant_sees_the_same_noise(short_prep, paper_gains, monkeypatch):
    import slipbench.closedloop.simulate as sim

    seen, draws = [], []
    real_simulate, real_noise = sim.simulate, sim.run_noise

    def spy_noise(*args, **kw):
        draws.append(args)
        return real_noise(*args, **kw)

    def spy(scenario, controller, runs, seed, **kw):
        seen.append((type(controller).__name__, scenario.plant, kw["noise"].tobytes()))
        return real_simulate(scenario, controller, runs, seed, **kw)

    monkeypatch.setattr(sim, "simulate", spy)
    monkeypatch.setattr(sim, "run_noise", spy_noise)
    res = mg.run_margins(
        short_prep,
        paper_gains,
        MonteCarlo(3, 7),
        axes=["delay", "wheel_base"],
        criterion=mg.parse_criterion("rms_e_y<=2x"),
    )
    assert draws == [(7, 3, short_prep.scenario.steps)]  # one draw, of the root seed
    assert len({s[2] for s in seen}) == 1
    assert len({s[0] for s in seen}) == 2
    assert len({s[1] for s in seen}) > 5  # many plants, one noise
    assert len(seen) == 2 + sum(len(mg.AXES[e.axis].plants(e.value, None)) for e in res.evaluations)


def test_margins_of_the_short_paper_run(short_prep, paper_gains):
    crit = mg.parse_criterion("rms_e_y<=2x")
    res = mg.run_margins(
        short_prep, paper_gains, MonteCarlo(2, 0), axes=["delay", "accel"], criterion=crit
    )
    assert res.controllers == ("canudas", "adaptive")
    for m in res.margins:
        evals = [e for e in res.evaluations if (e.controller, e.axis) == (m.controller, m.axis)]
        assert m.evaluations == len(evals)
        if m.margin is not None:  # the margin itself was evaluated and passed
            assert any(e.value == m.margin and e.passed for e in evals)
        if m.first_fail is not None:
            assert any(e.value == m.first_fail and not e.passed for e in evals)
        assert m.limit == pytest.approx(2 * m.ideal)
    ideal = {e.controller: e for e in res.evaluations if e.axis == "delay" and e.value == 0}
    for name, e in ideal.items():
        assert e.passed
        assert e.metric == pytest.approx(res.margin(name, "delay").ideal)


def test_cli_margins_writes_every_file(workdir, capsys, paper_gains):
    (workdir / "artifacts").mkdir()
    paper_gains.save(workdir / "artifacts" / "paper.h5")
    argv = ["margins", "configs/paper.yaml", "--set", "trajectory.duration=6", "--runs", "2"]
    argv += ["--controllers", "canudas,adaptive", "--axes", "delay,wheel_radius", "--out", "m"]
    assert main(argv) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "| controller | delay [samples] | wheel_radius [-] |" in out
    names = {p.name for p in (workdir / "m").iterdir()}
    expected = {"margins.csv", "margins.md", "margins.json", "report.html"}
    expected |= {"margins_delay.png", "margins_wheel_radius.png", ".slipbench-output"}
    assert names == expected, names
    body = json.loads((workdir / "m" / "margins.json").read_text())
    assert body["criterion"] == "rms_e_y<=2x"
    assert body["runs"] == 2
    assert {(r["controller"], r["axis"]) for r in body["margins"]} == {
        (c, a) for c in ("canudas", "adaptive") for a in ("delay", "wheel_radius")
    }
    rows = (workdir / "m" / "margins.csv").read_text().splitlines()
    assert rows[0].startswith("controller,axis,unit,margin,first_fail")
    assert len(rows) == 5
    assert all(",rms_e_y<=2x,2,0" in r for r in rows[1:])
    html = (workdir / "m" / "report.html").read_text()
    assert "<h2>Margins</h2>" in html
    assert "data:image/png;base64," in html
    for e in body["evaluations"]:
        assert e["metric"] is None or math.isfinite(e["metric"])
    assert np.all([isinstance(e["passed"], bool) for e in body["evaluations"]])


@pytest.mark.slow
def test_margins_on_a_local_cluster_equal_those_in_process(short_prep, paper_gains, monkeypatch):
    """... and the whole search (every scan and bisection round) runs on one cluster."""
    from slipbench.experiments import parallel

    opened, rounds = [], []
    real = parallel.dask_client

    def counted(*args, **kwargs):
        opened.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(parallel, "dask_client", counted)
    crit = mg.parse_criterion("rms_e_y<=2x")
    mc, axes = MonteCarlo(2, 3), ["delay", "lag"]
    here = mg.run_margins(short_prep, paper_gains, mc, axes=axes, criterion=crit)
    there = mg.run_margins(
        short_prep, paper_gains, mc, Executor("local", workers=2), axes=axes, criterion=crit,
        on_round=lambda r, n: rounds.append(r),
    )  # fmt: skip
    assert len(rounds) > 2
    assert len(opened) == 1
    assert there.scheduler == "local"
    assert here.margins == there.margins
    assert here.evaluations == there.evaluations


def test_cli_margins_json(workdir, capsys, paper_gains):
    (workdir / "artifacts").mkdir()
    paper_gains.save(workdir / "artifacts" / "paper.h5")
    argv = ["margins", "configs/paper.yaml", "--set", "trajectory.duration=4", "--runs", "1"]
    argv += ["--controllers", "canudas", "--axes", "lag", "--criterion", "rms_e_y<=0.3"]
    argv += ["--out", "j", "--json", "--no-plots", "--no-html"]
    assert main(argv) == 0, capsys.readouterr().err
    body = json.loads(capsys.readouterr().out)
    assert body["criterion"] == "rms_e_y<=0.3"
    assert body["margins"][0]["metric_limit"] == 0.3
    assert body["out"] == "j"
    assert sorted(p.name for p in (workdir / "j").iterdir()) == [
        ".slipbench-output",
        "margins.csv",
        "margins.json",
        "margins.md",
    ]


def test_a_margins_result_writes_its_json_and_draws_its_figures(short_prep, paper_gains, tmp_path):
    crit = mg.parse_criterion("rms_e_y<=2x")
    res = mg.run_margins(short_prep, paper_gains, MonteCarlo(2, 0), axes=["delay"], criterion=crit)
    written = res.write(tmp_path / "all", report="slipbench margins")
    assert [p.name for p in written][-1] == "report.html"
    body = json.loads((tmp_path / "all" / "margins.json").read_text())
    assert body == json.loads(json_text(res.to_json()))
    assert [p.name for p in res.plot(tmp_path / "plots")] == ["margins_delay.png"]
