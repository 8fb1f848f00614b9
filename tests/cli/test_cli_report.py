"""Recorded runs over the CLI: score == compare on a sim trace, --include-log, --json,
report.html (parsed, and rendered by chromium where it is installed), recorded references."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess

import pytest

import slipbench
from slipbench.closedloop.metrics import METRICS

from ..conftest import run_cli
from ..html_page import parse as _parse

FIGURES = ("xy.png", "slip.png", "errors.png", "inputs.png", "ellipsoid.png")


def _sim_trace(workdir, capsys):
    rc, _, err = run_cli(
        capsys, "sim", "--controller", "adaptive", "--out", "out/one", "--no-plots"
    )
    assert rc == 0, err
    return workdir / "out" / "one"


def test_score_of_a_sim_trace_equals_what_compare_reports_for_that_run(workdir, capsys):
    d = _sim_trace(workdir, capsys)
    rc, out, err = run_cli(capsys, "score", d / "trace.csv", "--json")
    assert rc == 0, err
    body = json.loads(out)  # one JSON object, nothing else on stdout
    with open(d / "metrics.csv", newline="") as f:
        per_run = {r["metric"]: r for r in csv.DictReader(f)}
    for metric in METRICS:
        got = body["metrics"][metric]
        if metric in ("slip_clip_fraction", "step_time_us"):
            assert got is None  # a log cannot tell: not available, never 0
            continue
        assert got == pytest.approx(float(per_run[metric]["mean"]), rel=1e-6, abs=1e-9), metric
    result = slipbench.score(d / "trace.csv", "configs/paper.yaml")  # the same through the API
    assert result.to_json() == body
    assert result.missing == ["slip_clip_fraction", "step_time_us"]
    assert result.values["rms_e_y"] == body["metrics"]["rms_e_y"]
    assert result.table().startswith(f"# trace: recorded run {d / 'trace.csv'}, scored against")


def test_score_of_an_estimators_trace_scores_its_bound_as_sim_did(workdir, capsys):
    from slipbench.closedloop.metrics import ESTIMATOR_METRICS

    argv = ["sim", "--controller", "adaptive", "--out", "out/est", "--no-plots"]
    argv += ["--set", "simulation.estimator=ekf", "--set", "trajectory.duration=20"]
    rc, _, err = run_cli(capsys, *argv)
    assert rc == 0, err
    d = workdir / "out" / "est"
    assert (d / "trace.csv").read_text().splitlines()[0].endswith(",i_r_bound,i_l_bound")
    rc, out, err = run_cli(capsys, "score", d / "trace.csv", "--json")
    assert rc == 0, err
    body = json.loads(out)
    with open(d / "metrics.csv", newline="") as f:
        per_run = {r["metric"]: r for r in csv.DictReader(f)}
    for metric in ESTIMATOR_METRICS:  # held to the design's delta* as compare holds them
        want = float(per_run[metric]["mean"])
        assert body["metrics"][metric] == pytest.approx(want, rel=1e-6, abs=1e-9), metric
    assert body["units"]["slip_bound_within_tolerance_fraction"] == "-"
    # an oracle's trace has no bound: its score is as it was
    plain = _sim_trace(workdir, capsys) / "trace.csv"
    rc, out, _ = run_cli(capsys, "score", plain, "--json")
    assert rc == 0
    assert not set(ESTIMATOR_METRICS) & set(json.loads(out)["metrics"])


def test_score_without_optional_columns_marks_them_not_available(workdir, capsys):
    d = _sim_trace(workdir, capsys)
    with open(d / "trace.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    keep = ["t", "x", "y", "theta", "x_ref", "y_ref", "theta_ref", "v_r", "v_l"]
    with open(workdir / "field.csv", "w") as f:
        f.write("# a field log without inputs and commands\n" + ",".join(keep) + "\n")
        for r in rows:
            f.write(",".join(r[k] for k in keep) + "\n")
    rc, out, err = run_cli(capsys, "score", "field.csv")
    assert rc == 0, err
    assert "| virtual_tv [-] | n/a |" in out
    assert "| saturation_fraction [-] | n/a |" in out
    assert "| wheel_tv [m/s] | n/a |" not in out
    assert "not available from this log: virtual_tv, saturation_fraction" in out


def test_compare_with_a_log_and_json_and_the_html_report(workdir, capsys):
    d = _sim_trace(workdir, capsys)
    args = ["compare", "--runs", "3", "--controllers", "canudas,slip_compensated,adaptive"]
    rc, out, err = run_cli(
        capsys, *args, "--include-log", d / "trace.csv", "--log-label", "field", "--json"
    )
    assert rc == 0, err
    body = json.loads(out)
    assert set(body["controllers"]) == {"canudas", "slip_compensated", "adaptive", "field"}
    assert body["controllers"]["field"]["step_time_us"]["runs"] == 0
    assert body["logs"] == {"field": str(d / "trace.csv")}
    assert "| metric [unit] | canudas | slip_compensated | adaptive | field |" in err
    report = workdir / "out" / "paper" / "report.html"
    page = _parse(report.read_text())
    assert page.images == {f"{f}" for f in FIGURES}
    assert all(src.startswith("data:image/png;base64,") for src in page.sources)
    heads = set(page.headings)
    for h in (
        "Metrics",
        "The paper's claims",
        "Figures",
        "Design: provenance and mu",
        "Certificate (slipbench's numpy check)",
        "Config",
    ):
        assert h in heads, h
    assert page.tables >= 4  # metrics, claims, provenance, certificate
    assert "field" in page.text
    assert "lyapunov_vertex_max_eig" in page.text
    assert "slip_error_tolerated (delta*)" in page.text  # computed at synth, stored, shown
    assert "ultimate level r^2 at delta_a" in page.text
    assert "for the LPV model (14) with a bounded estimate error" in page.text
    assert "slipbench compare --runs 3" in page.text  # the command that made it
    assert page.scripts == 0
    assert not page.remote
    rc, _, _ = run_cli(capsys, *args, "--no-html", "--out", "out/nohtml", "--no-plots")
    assert rc == 0
    assert not (workdir / "out" / "nohtml" / "report.html").exists()


def test_a_recorded_reference_config_runs(workdir, capsys):
    for name in ("lap", "lane_change"):
        rc, out, err = run_cli(
            capsys, "compare", f"configs/{name}.yaml", "--runs", "2", "--no-plots"
        )
        assert rc == 0, err
        assert "adaptive" in out


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed on this machine")
def test_chromium_renders_the_report_to_a_non_blank_image(workdir, capsys):
    rc, _, err = run_cli(capsys, "compare", "--runs", "2", "--controllers", "canudas,adaptive")
    assert rc == 0, err
    report = workdir / "out" / "paper" / "report.html"
    png = workdir / "shot.png"
    subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            f"--screenshot={png}",
            "--window-size=1200,2400",
            report.as_uri(),
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    from PIL import Image

    im = Image.open(png).convert("L")
    lo, hi = im.getextrema()
    assert hi - lo > 100  # text and figures, not a blank page
    hist = im.histogram()
    assert sum(hist[:200]) > 0.01 * im.size[0] * im.size[1]  # a real share of dark pixels


def test_sweep_writes_a_self_contained_report(workdir, capsys):
    args = ["sweep", "--grid", "design.R=[1,1],[10,10]", "--scheduler", "none", "--out", "out/sw"]
    rc, out, err = run_cli(capsys, *args, "--compare", "--runs", "2")
    assert rc == 0, err
    page = _parse((workdir / "out" / "sw" / "report.html").read_text())
    assert {"sweep_mu.png", "frontier.png", "tuning_frontier.png"} <= page.images
    assert {"Points", "Tuning verdict", "Figures", "Base config"} <= set(page.headings)
    assert page.tables >= 1
    assert "verdict" in page.text.lower()
    assert page.scripts == 0
    assert "report: out/sw/report.html" in out
