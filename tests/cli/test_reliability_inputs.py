# ruff: noqa: F811, PT018, RUF059 (fixtures imported from test_reliability; compact checks)
"""Reliability, the input side: resource exhaustion before any check, numbers, small cases.

Each case gives one line on stderr, the documented exit code, no traceback, no Python warning
and no file created or changed (the matrix of ``test_reliability.py``, whose fixtures and
``tree()`` check are reused).  Cases that would exhaust the machine if they regressed (a grid
of 10^9 points, an alias bomb, 10^12 runs, special files) run in a subprocess under a memory
limit and a timeout.
"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from slipbench.cli import main

from ..conftest import PAPER_YAML, run_child
from .test_reliability import (  # noqa: F401 (fixtures)
    LOG_HEAD,
    _check,
    _materialise,
    good_artifact,
    paper_data,
    tree,
    workdir,
)

EXE = [sys.executable, "-m", "slipbench"]
MEMORY_LIMIT = 3 * 2**30  # the address space a guarded subprocess may use
pytestmark = pytest.mark.bad_input


def _limit() -> None:  # pragma: no cover - runs in the child
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def _guarded(root: Path, argv, code: int, needle: str, timeout: float = 90.0) -> str:
    """In a subprocess under :data:`MEMORY_LIMIT` and ``timeout``: as :func:`_check`."""
    before = tree(root)
    proc = run_child(
        [*EXE, *map(str, argv)],
        cwd=root,
        timeout=timeout,
        preexec_fn=_limit,
        env={**os.environ, "PYTHONWARNINGS": "always"},
    )
    err = proc.stderr
    assert proc.returncode == code, (proc.returncode, err[-2000:])
    assert err.startswith("slipbench: error: "), err[-2000:]
    assert err.count("\n") == 1, err[-2000:]
    assert needle in err, err
    assert "Warning" not in err
    assert tree(root) == before, "a bad input created or changed a file"
    _no_stage(root)
    return err


def _no_stage(root: Path) -> None:
    left = [p.name for p in root.rglob("*") if p.name.startswith(".stage-")]
    assert not left, left


# ----------------------------------------------------------------- 1. resource exhaustion

BIG_GRID = [
    "--grid",
    "design.slip.1=0.1:0.3:0.0002",
    "--grid",
    "design.slip.0=0:0.1:0.0001",
    "--grid",
    "sample_time=0.01:0.1:0.0001",
]


def test_sweep_grid_total_is_capped_before_the_product(workdir):
    _guarded(workdir, ["sweep", "paper.yaml", *BIG_GRID], 2, "grid points")


def test_sweep_grid_file_total_is_capped(workdir, capsys):
    grid = {"grid": {"design.slip.1": "0.1:0.3:0.0002", "design.slip.0": "0:0.1:0.0001"}}
    _materialise(workdir, {"g.yaml": grid})
    _check(workdir, capsys, ["sweep", "paper.yaml", "--grid-file", "g.yaml"], 2, "grid points")


def _bomb(levels: int = 9) -> str:
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for k in range(1, levels):
        refs = ",".join([f"*a{k - 1}"] * 9)
        lines.append(f"a{k}: &a{k} [{refs}]")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("where", ["config", "set", "grid-file"])
def test_yaml_alias_bomb_is_refused_at_load(workdir, where):
    _materialise(workdir, {"bomb.yaml": _bomb()})
    argv = {
        "config": ["synth", "bomb.yaml"],
        "set": ["synth", "paper.yaml", "--set", "name=" + _bomb().replace("\n", ", ")],
        "grid-file": ["sweep", "paper.yaml", "--grid-file", "bomb.yaml"],
    }[where]
    if where == "set":  # a flow mapping on one line, the bomb inside it
        argv[-1] = "name={" + _bomb().strip().replace("\n", ", ") + "}"
    _guarded(workdir, argv, 2, "aliases expand to more than")


def test_a_normal_config_with_aliases_loads(workdir, capsys):
    from slipbench.config.load import yaml_mapping

    text = "a: &v [0.4, 1.5]\nb: {c: *v, d: [*v, *v]}\n"
    assert yaml_mapping(text, "c")["b"]["d"] == [[0.4, 1.5], [0.4, 1.5]]
    assert yaml_mapping(PAPER_YAML.read_text(), "p") == yaml.safe_load(PAPER_YAML.read_text())


@pytest.mark.parametrize("runs", ["1000000000000", str(2**63)])
@pytest.mark.parametrize("command", ["compare", "sweep"])
def test_huge_runs_are_refused_with_what_fits(workdir, runs, command):
    argv = [command, "paper.yaml", "--runs", runs, "--no-plots"]
    if command == "sweep":
        argv = [command, "paper.yaml", "--compare", "--runs", runs, "--grid", "design.R.0=1,2"]
    _guarded(workdir, argv, 2, "would fit")


@pytest.mark.parametrize("value", ["1.0e+9", "1.0e+308", "1e9"])
@pytest.mark.parametrize("command", ["compare", "sim"])
def test_huge_duration_is_refused_naming_the_key(workdir, value, command):
    argv = [command, "paper.yaml", "--set", f"trajectory.duration={value}"]
    if command != "synth":
        argv.append("--no-plots")
    else:
        argv += ["--out", "artifacts/x.h5", "--no-advice"]
    _guarded(workdir, argv, 2, "trajectory.duration")


def _csv_config(root: Path, csv_text: str | None = None) -> None:
    files = {"c.yaml": {**paper_data(), "trajectory": {"kind": "csv", "path": "r.csv"}}}
    if csv_text is not None:
        files["r.csv"] = csv_text
    _materialise(root, files)


def test_a_csv_beyond_the_size_bound_is_refused_without_reading(workdir):
    _csv_config(workdir)
    with open(workdir / "r.csv", "wb") as f:  # sparse: 8 GB of nothing, costs no disk
        f.write(b"t,x,y\n")
        f.truncate(8 * 2**30)
    _guarded(workdir, ["compare", "c.yaml", "--no-plots"], 2, "larger than the bound", timeout=60)


@pytest.mark.parametrize("form", ["t,x,y", "t,v_r_ref,v_l_ref"])
def test_a_csv_beyond_the_row_bound_is_refused(workdir, capsys, monkeypatch, form):
    monkeypatch.setenv("SLIPBENCH_MAX_CSV_ROWS", "500")
    row = "{:.1f},0.5,0.5\n" if form.endswith("ref") else "{:.1f},{:.2f},0\n"
    text = form + "\n" + "".join(row.format(0.1 * k, 0.01 * k) for k in range(2000))
    _csv_config(workdir, text)
    _check(workdir, capsys, ["compare", "c.yaml", "--no-plots"], 2, "more than 500 data rows")


def _fifo(root: Path, name: str) -> str:
    os.mkfifo(root / name)
    return name


SPECIAL_CASES = [
    # (id, argv builder, needle)
    ("config-dev-zero", lambda r: ["synth", "/dev/zero"], "not a regular file"),
    ("config-fifo", lambda r: ["synth", _fifo(r, "c.yaml")], "not a regular file"),
    ("score-log-dev-zero", lambda r: ["score", "/dev/zero", "--config", "paper.yaml"], "regular"),
    (
        "score-log-fifo",
        lambda r: ["score", _fifo(r, "log.csv"), "--config", "paper.yaml"],
        "not a regular file",
    ),
    ("score-log-directory", lambda r: ["score", "adir", "--config", "paper.yaml"], "directory"),
    (
        "trajectory-fifo",
        lambda r: (_csv_config(r), _fifo(r, "r.csv"), ["compare", "c.yaml", "--no-plots"])[-1],
        "not a regular file",
    ),
    (
        "trajectory-dev-zero",
        lambda r: ["compare", "paper.yaml", "--set", "trajectory={kind: csv, path: /dev/zero}"],
        "not a regular file",
    ),
    (
        "gains-dev-zero",
        lambda r: ["compare", "paper.yaml", "--gains", "/dev/zero", "--no-plots"],
        "not a regular file",
    ),
    (
        "gains-fifo",
        lambda r: ["compare", "paper.yaml", "--gains", _fifo(r, "g.h5"), "--no-plots"],
        "not a regular file",
    ),
    ("export-fifo", lambda r: ["export", _fifo(r, "g.h5")], "not a regular file"),
    (
        "grid-file-fifo",
        lambda r: ["sweep", "paper.yaml", "--grid-file", _fifo(r, "g.yaml")],
        "not a regular file",
    ),
    (
        "grid-file-directory",
        lambda r: ["sweep", "paper.yaml", "--grid-file", "adir"],
        "is a directory",
    ),
    (
        "include-log-fifo",
        lambda r: ["compare", "paper.yaml", "--include-log", _fifo(r, "l.csv"), "--no-plots"],
        "not a regular file",
    ),
]


@pytest.mark.parametrize(
    ("build", "needle"), [c[1:] for c in SPECIAL_CASES], ids=[c[0] for c in SPECIAL_CASES]
)
def test_file_inputs_accept_regular_files_only(workdir, build, needle):
    argv = build(workdir)
    _guarded(workdir, argv, 2, needle, timeout=60)


# ----------------------------------------------------------------------------- 6. numbers


@pytest.mark.parametrize(
    ("value", "needle"),
    [
        ("-0.01", "expected greater than or equal to 0; found -0.01"),
        ("-1e-300", "expected greater than or equal to 0"),
        (".nan", "expected a finite number; found nan"),
        (".inf", "expected a finite number; found inf"),
        ("-.inf", "expected a finite number; found -inf"),
        ("'0.01'", "expected a valid number"),
        ("[0.01, 0.02]", "expected a valid number"),
    ],
    ids=["negative", "tiny-negative", "nan", "inf", "minus-inf", "string", "list"],
)
@pytest.mark.parametrize("command", ["compare", "sweep"])
def test_slip_error_bound_must_be_finite_and_non_negative(workdir, capsys, value, needle, command):
    key = "simulation.noise.slip_error_bound"
    argv = [command, "paper.yaml", "--set", f"{key}={value}"]
    argv += ["--no-plots"] if command == "compare" else ["--grid", "sample_time=0.1", "--compare"]
    _check(workdir, capsys, argv, 2, (f"{key}: ", needle))


@pytest.mark.parametrize(
    "item",
    [
        "robot.wheel_base=1e308",
        "robot.wheel_base=1.0e+308",
        "robot.max_wheel_speed=1.0e+308",
        "design.R=[1.0e+308, 1.0e+308]",
        "design.R.0=1e308",
        "design.Q=[1e308, 1, 1]",
        "sample_time=1.0e+300",
        "design.error_max=[1e308, 0.5, 0.5]",
    ],
)
def test_huge_numbers_are_refused_in_one_line(workdir, capsys, item):
    argv = ["synth", "paper.yaml", "--out", "artifacts/x.h5", "--no-advice", "--set", item]
    before = tree(workdir)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rc = main(argv)
    out, err = capsys.readouterr()
    assert rc in (2, 3), (rc, err)
    assert err.count("\n") == 1 and err.startswith("slipbench: error: "), err
    assert "internal error" not in err and "solver" not in err, err
    assert item.split("=")[0].split(".")[1 if "." in item.split("=")[0] else 0] in err, err
    assert not caught, [str(w.message) for w in caught]
    assert tree(workdir) == before


@pytest.mark.parametrize(
    ("value", "needle"),
    [
        ("-0.01", "greater than or equal to 0"),
        ("nan", "number"),
        (".nan", "finite"),
        (".inf", "finite"),
        ("0.2", "width"),  # the paper's slip range [0.1, 0.3] is 0.2 wide
        ("0.5", "width"),
    ],
)
def test_a_meaningless_slip_estimate_error_is_refused_in_one_line(workdir, capsys, value, needle):
    """Issue 20: delta < 0, NaN, infinite or >= the slip range's width: exit 2, one line that
    names the key, nothing written (before any solve)."""
    argv = ["synth", "paper.yaml", "--out", "artifacts/x.h5", "--set"]
    argv.append(f"design.slip_estimate_error={value}")
    _check(workdir, capsys, argv, 2, ("design.slip_estimate_error", needle))


@pytest.mark.parametrize("text", ["sample_time: 1e-1", "sample_time: 1E-1", "sample_time: +1e-1"])
def test_yaml_floats_without_a_dot_are_numbers_in_a_file(workdir, text):
    src = PAPER_YAML.read_text().replace("sample_time: 0.1", text, 1)
    assert src != PAPER_YAML.read_text()
    from slipbench.config import load_config

    (workdir / "c.yaml").write_text(src)
    assert load_config(workdir / "c.yaml").sample_time == 0.1


@pytest.mark.parametrize("value", ["1e-1", "1.0e-1", "10e-2"])
def test_yaml_floats_without_a_dot_are_numbers_in_set(workdir, value):
    from slipbench.config import load_config

    assert load_config("paper.yaml", [f"sample_time={value}"]).sample_time == pytest.approx(0.1)


def test_yaml_1e308_is_a_number(workdir):
    from slipbench.config import load_config

    cfg = load_config("paper.yaml", ["simulation.divergence_limit=1e308"])
    assert cfg.simulation.divergence_limit == 1e308


FULL_WIDTH = [
    ("set-value", ["synth", "paper.yaml", "--set", "sample_time=１２"], "sample_time"),
    ("runs", ["compare", "paper.yaml", "--runs", "１２", "--no-plots"], "--runs"),
    ("seed", ["compare", "paper.yaml", "--seed", "１２", "--no-plots"], "--seed"),
    ("grid-range", ["sweep", "paper.yaml", "--grid", "design.R.0=１:２:1"], "ASCII"),
]


@pytest.mark.parametrize(
    ("argv", "needle"), [c[1:] for c in FULL_WIDTH], ids=[c[0] for c in FULL_WIDTH]
)
def test_full_width_digits_are_refused(workdir, capsys, argv, needle):
    _check(workdir, capsys, argv, 2, needle)


def test_full_width_digits_in_a_csv_are_refused(workdir, capsys):
    text = "t,x,y\n" + "".join(f"{0.1 * k:.1f},{0.01 * k:.2f},0\n" for k in range(40))
    _csv_config(workdir, text.replace("0.1,0.01,0", "0.1,０.０１,0"))
    _check(workdir, capsys, ["compare", "c.yaml", "--no-plots"], 2, "ASCII")


def test_full_width_digits_in_a_config_file_are_refused(workdir, capsys):
    src = PAPER_YAML.read_text().replace("sample_time: 0.1", "sample_time: ０.１", 1)
    _materialise(workdir, {"c.yaml": src})
    _check(workdir, capsys, ["synth", "c.yaml"], 2, "sample_time")


def _log(
    rows: int = 40,
    dt: float = 0.1,
    jump_at: int | None = None,
    big: float | None = None,
    jump: float = 1e300,
):
    """A log of ``rows`` samples ``dt`` apart; the step after row ``jump_at`` is ``jump`` [s]
    (1e300 s only as the last step: after it, 0.1 s steps round away to duplicated times,
    which the reader refuses)."""
    lines = [LOG_HEAD]
    t = 0.0
    for k in range(rows):
        x = 0.01 * k
        if big is not None and k == 5:
            x = big
        lines.append(f"{t!r},{x!r},0,0,{0.01 * k!r},0,0\n")
        t += jump if jump_at == k else dt
    return "".join(lines)


def _score(workdir, capsys, text: str, *extra) -> tuple[int, str, str, list]:
    _materialise(workdir, {"log.csv": text})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rc = main(["score", "log.csv", "--config", "paper.yaml", *extra])
    out, err = capsys.readouterr()
    return rc, out, err, [str(w.message) for w in caught]


@pytest.mark.parametrize("big", [1e308, -1e308])
def test_a_log_with_huge_values_scores_without_warnings(workdir, capsys, big):
    rc, out, err, caught = _score(workdir, capsys, _log(big=big), "--json")
    assert rc == 0, err
    assert not caught, caught
    assert "Warning" not in err
    body = json.loads(out, parse_constant=lambda c: pytest.fail(f"{c} in JSON output"))
    assert body["metrics"]["rms_e_y"] is None or abs(body["metrics"]["rms_e_y"]) < 1e308
    rc, out, err, caught = _score(workdir, capsys, _log(big=big))
    assert rc == 0 and not caught, (err, caught)
    assert "inf" not in out.replace("info", "")


def test_json_writers_emit_null_for_non_finite():
    from slipbench.report.tables import json_text

    text = json_text({"a": float("inf"), "b": [float("nan"), 1.0], "c": {"d": -float("inf")}})
    assert json.loads(text) == {"a": None, "b": [None, 1.0], "c": {"d": None}}
    assert json.loads(json_text((float("nan"), {"e": (float("inf"),)}))) == [None, {"e": [None]}]


#: The JSON texts that must not go through json_text: hashed payloads whose bytes are part of
#: stored hashes (config hash, artefact attribute hash, the artefact's solver_options text).
JSON_HASH_PAYLOADS = {"config/load.py": 1, "design/artifact.py": 1, "design/gains.py": 1}


def test_every_json_writer_goes_through_json_text():
    import ast

    import slipbench

    root = Path(slipbench.__file__).parent
    found = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if rel == "io.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (
                isinstance(node, ast.Attribute)
                and node.attr in ("dumps", "dump")
                and isinstance(node.value, ast.Name)
                and node.value.id == "json"
            ):
                found[rel] = found.get(rel, 0) + 1
    assert found == JSON_HASH_PAYLOADS, found


@pytest.mark.parametrize(
    ("log", "needle"),
    [
        (_log(dt=0.05), "differs from sample_time"),
        (_log(jump_at=38), "jumps by 1e+300 s at line 41"),
        (_log(jump_at=10, jump=1000.0), "jumps by 1000 s at line 13"),
    ],
    ids=["other-rate", "time-jump", "time-jump-mid"],
)
def test_a_log_with_another_rate_or_a_jump_is_scored_with_a_warning(workdir, capsys, log, needle):
    rc, out, err, caught = _score(workdir, capsys, log)
    assert rc == 0, err
    assert not caught, caught
    assert err.startswith("slipbench: warning: ") and err.count("\n") == 1, err
    assert needle in err, err


def test_compare_warns_about_an_included_log_at_another_rate(workdir, capsys):
    _materialise(workdir, {"log.csv": _log(dt=0.05)})
    argv = ["compare", "paper.yaml", "--runs", "1", "--no-plots", "--no-html"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rc = main([*argv, "--controllers", "canudas", "--include-log", "log.csv"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert not caught, [str(w.message) for w in caught]
    lines = [line for line in err.splitlines() if "log.csv" in line]
    assert len(lines) == 1, err
    assert lines[0].startswith("slipbench: warning: log.csv: ")
    assert "differs from sample_time" in lines[0]


def test_a_bom_is_stripped_from_a_csv_and_a_yaml(workdir, capsys):
    from slipbench.config import load_config

    text = "t,x,y\n" + "".join(f"{0.1 * k:.1f},{0.01 * k:.2f},0\n" for k in range(40))
    _csv_config(workdir, "\ufeff" + text)
    (workdir / "b.yaml").write_text("\ufeff" + PAPER_YAML.read_text(), encoding="utf-8")
    assert load_config(workdir / "b.yaml").name == "paper"
    from slipbench.closedloop.recorded import read_table

    assert read_table(workdir / "r.csv").has("t", "x", "y")
    rc, _, err, _ = _score(workdir, capsys, "\ufeff" + _log())
    assert rc == 0, err


# -------------------------------------------------------------------------- 8. small ones


def test_yaml_merge_keys_are_accepted(workdir, capsys):
    from slipbench.config import load_config
    from slipbench.config.load import yaml_mapping

    robot = (
        "robot:\n  wheel_base: 0.5            # b [m]\n  max_wheel_speed: 2.5       # v^M [m/s]\n"
    )
    assert robot in PAPER_YAML.read_text()
    merged = "robot:\n  <<: &d {wheel_base: 0.5, max_wheel_speed: 2.0}\n  max_wheel_speed: 2.5\n"
    (workdir / "m.yaml").write_text(PAPER_YAML.read_text().replace(robot, merged))
    cfg = load_config(workdir / "m.yaml")
    assert (cfg.robot.wheel_base, cfg.robot.max_wheel_speed) == (0.5, 2.5)
    # the merge and the duplicate check together: an explicit key overrides a merged one
    assert yaml_mapping("a: &a {x: 1, y: 2}\nb:\n  <<: *a\n  x: 3\n", "m")["b"] == {"x": 3, "y": 2}
    with pytest.raises(Exception, match="duplicate key 'x'"):
        yaml_mapping("a: &a {x: 1}\nb:\n  <<: *a\n  x: 3\n  x: 4\n", "m")
    rc = main(["synth", "m.yaml", "--out", "artifacts/paper.h5"])
    assert rc == 0, capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["init", "--out", "adir"], "adir: is a directory"),
        (["init", "--out", "adir", "--force"], "adir: is a directory"),
        (["init", "--out", ""], "--out"),
        (["init", "--out", " "], "--out"),
        (["export", "artifacts/paper.h5", "--out", "afile"], "afile is a file, not a directory"),
        (["compare", "paper.yaml", "--out", "afile", "--runs", "1"], "afile is a file, not a"),
    ],
    ids=[
        "init-dir",
        "init-dir-force",
        "init-empty",
        "init-blank",
        "export-out-file",
        "compare-out-file",
    ],
)
def test_output_paths_refused_clearly(workdir, capsys, argv, needle):
    err = _check(workdir, capsys, argv, 2, needle)
    assert "--force" not in err.replace("give --force", "") or "give --force" not in err


def test_a_huge_header_gives_a_bounded_line(workdir, capsys):
    header = ",".join(f"c{k}" for k in range(300_000))
    _csv_config(workdir, header + "\n" + "1," * 299_999 + "1\n")
    err = _check(workdir, capsys, ["compare", "c.yaml", "--no-plots"], 2, "missing column")
    assert len(err) < 500, len(err)


def test_a_path_escaping_to_a_system_file_does_not_echo_it(workdir, capsys):
    secret = workdir / "secret.txt"
    secret.write_text("root:x:0:0:root:/root:/bin/bash\n" * 5)
    rel = os.path.relpath(secret, workdir / "adir")
    _materialise(
        workdir,
        {"adir/c.yaml": {**paper_data(), "trajectory": {"kind": "csv", "path": rel}}},
    )
    err = _check(workdir, capsys, ["compare", "adir/c.yaml", "--no-plots"], 2, "secret.txt")
    assert "root:x" not in err, err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["synth", "paper.yaml", "--set", "design.R=[" + "5," * 100_000], "--set design.R: value"),
        (["synth", "paper.yaml", "--set", "name=" + "x" * 100_000 + ": [1"], "--set name: value"),
        (["sweep", "paper.yaml", "--grid", "design.R.0=" + "1:" * 50_000], "--grid 'design.R.0="),
    ],
    ids=["set-unparsable", "set-long-value", "grid-long"],
)
def test_quoted_user_content_is_bounded(workdir, capsys, argv, needle):
    """The error names the option and quotes the start of what was given, cut with '...'."""
    err = _check(workdir, capsys, argv, 2, (needle, "...", "not valid YAML"))
    assert len(err) < 600, len(err)


# ------------------------------------------------------------- 10. plant keys (issue 21)

PLANT_CASES = [
    ("delay-negative", "robot.input_delay=-1", "expected greater than or equal to 0"),
    ("delay-fraction", "robot.input_delay=1.5", "expected a valid integer; found 1.5"),
    ("delay-float", "robot.input_delay=2.0", "expected a valid integer; found 2.0"),
    ("delay-nan", "robot.input_delay=.nan", "expected a valid integer; found nan"),
    ("delay-bool", "robot.input_delay=true", "expected a valid integer"),
    ("delay-string", "robot.input_delay='2'", "expected a valid integer"),
    ("delay-whole-run", "robot.input_delay=600", "fewer samples than the run's 600"),
    ("delay-huge", "robot.input_delay=10000000000000", "fewer samples than the run's 600"),
    ("tau-negative", "robot.motor_time_constant=-0.01", "expected greater than or equal to 0"),
    ("tau-nan", "robot.motor_time_constant=.nan", "expected a finite number; found nan"),
    ("tau-inf", "robot.motor_time_constant=.inf", "expected a finite number; found inf"),
    ("accel-zero", "robot.max_wheel_accel=0", "expected greater than 0; found 0"),
    ("accel-negative", "robot.max_wheel_accel=-2.5", "expected greater than 0"),
    ("accel-nan", "robot.max_wheel_accel=.nan", "expected a finite number"),
    ("base-one", "simulation.model_error.wheel_base=1.0", "expected less than 1"),
    ("base-minus-one", "simulation.model_error.wheel_base=-1", "expected greater than -1"),
    ("radius-one", "simulation.model_error.wheel_radius=[0.0, 1.0]", "expected less than 1"),
    ("radius-below", "simulation.model_error.wheel_radius=[-1.5, 0]", "greater than -1"),
    ("radius-nan", "simulation.model_error.wheel_radius=[.nan, 0]", "expected a finite number"),
    ("radius-one-number", "simulation.model_error.wheel_radius=0.1", "expected a valid tuple"),
    ("substeps-zero", "simulation.substeps=0", "expected greater than or equal to 1"),
    ("substeps-fraction", "simulation.substeps=2.5", "expected a valid integer"),
    ("substeps-huge", "simulation.substeps=1000000", "expected less than or equal to 1000"),
]


@pytest.mark.parametrize(
    ("item", "needle"), [c[1:] for c in PLANT_CASES], ids=[c[0] for c in PLANT_CASES]
)
@pytest.mark.parametrize("command", ["compare", "sim"])
def test_bad_plant_keys_are_refused_in_one_line(workdir, capsys, item, needle, command):
    key = item.partition("=")[0].rsplit(".", 1)[0] if "wheel_radius" in item else ""
    key = key or item.partition("=")[0]
    argv = [command, "paper.yaml", "--set", item, "--no-plots"]
    _check(workdir, capsys, argv, 2, (f"{key}", needle))


@pytest.mark.parametrize(
    ("grid", "needle"),
    [
        ("robot.input_delay=0,-1", "expected greater than or equal to 0; found -1"),
        # a start:stop:step range gives floats, which an integer key refuses: list the values
        ("robot.input_delay=0:2:1", "expected a valid integer; found 0.0"),
        ("robot.max_wheel_accel=0,1", "expected greater than 0; found 0"),
        ("simulation.model_error.wheel_base=0.5:1.0:0.5", "expected less than 1; found 1.0"),
    ],
    ids=["delay-list", "delay-range", "accel", "wheel-base"],
)
def test_a_bad_plant_key_in_a_sweep_grid_is_refused_before_any_point(workdir, capsys, grid, needle):
    argv = ["sweep", "paper.yaml", "--grid", grid, "--compare"]
    _check(workdir, capsys, argv, 2, (grid.partition("=")[0], needle))


# ------------------------------------------------------------ 11. slipbench margins (issue 21)

MARGINS_CASES = [
    ("axis-unknown", ["--axes", "delay,latency"], "--axes: unknown axis 'latency'"),
    ("axis-twice", ["--axes", "lag,lag"], "an axis is named twice"),
    ("axis-none", ["--axes", ","], "--axes: name at least one of delay"),
    ("criterion-metric", ["--criterion", "rms_e_z<=2x"], "unknown metric 'rms_e_z'"),
    ("criterion-diverged", ["--criterion", "diverged_fraction<=1"], "unknown metric"),
    # issue 36: wall time would make the margins depend on the machine's load
    (
        "criterion-timing",
        ["--criterion", "step_time_us<=2x"],
        ("step_time_us is wall time", "expected one of rms_e_x, rms_e_y"),
    ),
    ("criterion-timing-absolute", ["--criterion", "step_time_us<=50"], "is wall time"),
    ("criterion-malformed", ["--criterion", "rms_e_y<2x"], "expected METRIC<=Kx"),
    ("criterion-no-bound", ["--criterion", "rms_e_y<="], "expected METRIC<=Kx"),
    ("criterion-zero", ["--criterion", "rms_e_y<=0x"], "the bound must be a positive number"),
    ("criterion-number", ["--criterion", "rms_e_y<=1.2.3"], "the bound must be a positive"),
    ("criterion-inf", ["--criterion", "rms_e_y<=1e999"], "the bound must be a positive"),
    ("runs-zero", ["--runs", "0"], "--runs"),
    ("runs-word", ["--runs", "many"], "--runs"),
    ("seed-negative", ["--seed", "-1"], "--seed"),
    ("controller-unknown", ["--controllers", "pid"], "pid"),
    ("controllers-empty", ["--controllers", ","], "--controllers"),
    ("config-error", ["--set", "robot.input_delay=-1"], "robot.input_delay"),
    ("config-key", ["--set", "simulation.margins=1"], "simulation.margins"),
    ("scheduler-bad", ["--scheduler", "dask"], "--scheduler 'dask'"),
    ("workers-address", ["--scheduler", "tcp://127.0.0.1:1", "--workers", "2"], "--workers"),
]


@pytest.mark.parametrize(
    ("extra", "needle"), [c[1:] for c in MARGINS_CASES], ids=[c[0] for c in MARGINS_CASES]
)
def test_bad_margins_inputs_are_refused_in_one_line(workdir, capsys, extra, needle):
    argv = ["margins", "paper.yaml", "--out", "out/margins", *extra]
    _check(workdir, capsys, argv, 2, needle)


def test_a_criterion_names_the_metrics_allowed_and_never_a_timing_one():
    from slipbench.closedloop.metrics import METRICS, TIMING_METRICS
    from slipbench.errors import UsageError
    from slipbench.experiments.margins import CRITERION_METRICS, parse_criterion

    assert "step_time_us" in TIMING_METRICS
    assert set(CRITERION_METRICS) == set(METRICS) - {"diverged_fraction", *TIMING_METRICS}
    for metric in TIMING_METRICS:
        with pytest.raises(UsageError) as info:
            parse_criterion(f"{metric}<=2x")
        line = str(info.value)
        assert f"expected one of {', '.join(CRITERION_METRICS)}" in line
        assert all(m not in line.split("expected one of")[1] for m in TIMING_METRICS)
    for metric in CRITERION_METRICS:
        assert parse_criterion(f"{metric}<=2x").metric == metric


def test_margins_api_refuses_runs_zero_before_any_work(workdir, monkeypatch):
    import slipbench
    from slipbench.errors import UsageError

    monkeypatch.chdir(workdir)
    before = tree(workdir)
    with pytest.raises(UsageError, match="runs must be >= 1"):
        slipbench.margins("paper.yaml", runs=0, controllers=["canudas"])
    assert tree(workdir) == before


# --------------------------------------------------------------- 12. ROS 2 bags (issue 22)


def _bag(root: Path, name: str, topics: dict, **kw) -> str:
    from ..bags import fixtures as B

    B.write_bag(root / name, topics, **kw)
    return name


def _odom_msgs(n: int = 10, stamps=None, nan_at: int | None = None, store: str = "humble"):
    from ..bags import fixtures as B

    ts = B.typestore(store)
    stamps = [10**18 + k * 10**8 for k in range(n)] if stamps is None else stamps
    return (
        "nav_msgs/msg/Odometry",
        [
            B.odometry(ts, s, math.nan if k == nan_at else 0.1 * k, 0.0, 0.0, 1.0, 0.0)
            for k, s in enumerate(stamps)
        ],
    )


def _truncated(root: Path) -> str:
    from ..bags import fixtures as B

    name = _bag(root, "cut", {"/odom": _odom_msgs()})
    f = B.the_file(root / name)
    f.write_bytes(f.read_bytes()[:-40])
    return name


def _corrupt_db3(root: Path) -> str:
    from ..bags import fixtures as B

    name = _bag(root, "bad", {"/odom": _odom_msgs()}, storage="sqlite3")
    f = B.the_file(root / name)
    data = bytearray(f.read_bytes())
    data[100:4000] = b"\xff" * 3900
    f.write_bytes(bytes(data))
    return name


def _joint_states(root: Path) -> str:
    from ..bags import fixtures as B

    ts = B.typestore("jazzy")
    msgs = [
        B.joint_state(ts, 10**18 + k * 10**8, ["r_wheel", "l_wheel"], [12.0, 11.0])
        for k in range(100)
    ]
    return _bag(root, "js", {"/joint_states": ("sensor_msgs/msg/JointState", msgs)}, store="jazzy")


def _plan(root: Path) -> str:
    from ..bags import fixtures as B

    ts = B.typestore()
    x = np.arange(50) * 0.1
    msg = B.path(ts, 10**18, [0] * 50, x, 0 * x, 0 * x)
    return _bag(root, "plan", {"/plan": ("nav_msgs/msg/Path", [msg])})


def _pose_only(root: Path) -> str:
    from ..bags import fixtures as B

    ts = B.typestore()
    msgs = [B.pose_stamped(ts, 10**18 + k * 10**8, 0.1 * k, 0, 0) for k in range(10)]
    return _bag(root, "poses", {"/pose": ("geometry_msgs/msg/PoseStamped", msgs)})


def _strings(root: Path) -> str:
    from ..bags import fixtures as B

    ts = B.typestore()
    msgs = [B.string(ts, 0, "x")] * 10
    received = {"/odom": [10**18 + k * 10**8 for k in range(10)]}
    return _bag(root, "text", {"/odom": ("std_msgs/msg/String", msgs)}, received=received)


def _with_odom(root: Path, name: str) -> str:
    """A copy of bag ``name`` with an /odom topic added (its own messages kept)."""
    from rosbags.highlevel import AnyReader

    from ..bags import fixtures as B

    with AnyReader([root / name], default_typestore=B.typestore()) as r:
        topics = {}
        for c in r.connections:
            msgs = [r.deserialize(raw, c.msgtype) for _, _, raw in r.messages([c])]
            topics[c.topic] = (c.msgtype, msgs)
    return _bag(root, f"{name}-odom", {**topics, "/odom": _odom_msgs(100)})


def _empty_file(root: Path) -> str:
    (root / "empty.mcap").write_bytes(b"")
    return "empty.mcap"


# (id, builder of the bag in the working directory -> its name, extra options, needle)
BAG_LOG_CASES = [
    ("missing", lambda r: "nope.mcap", [], "nope.mcap: no such bag (expected a rosbag2 bag"),
    ("empty-file", _empty_file, [], "empty.mcap: empty file, expected a rosbag2 bag"),
    (
        "empty-bag",
        lambda r: _bag(r, "none", {"/odom": ("nav_msgs/msg/Odometry", [])}),
        [],
        "none: empty bag (no messages)",
    ),
    (
        "topic-absent",
        _pose_only,
        [],
        "no topic '/odom' (--pose-topic); the bag has: /pose (geometry_msgs/msg/PoseStamped, 10 m",
    ),
    (
        "type-cannot-serve",
        _strings,
        [],
        "topic /odom is std_msgs/msg/String, which cannot serve as the log's pose (--pose-topic)",
    ),
    (
        "few-poses",
        lambda r: _bag(r, "few", {"/odom": _odom_msgs(3)}),
        [],
        "topic /odom: 3 messages, at least 4 are required",
    ),
    (
        "stamps-repeat",
        lambda r: _bag(
            r, "dup", {"/odom": _odom_msgs(stamps=[10**18 + (k // 3) for k in range(10)])}
        ),
        [],
        "message 2: stamp 0 s (from the first) is not after the previous 0 s (duplicated time)",
    ),
    (
        "nan-pose",
        lambda r: _bag(r, "nan", {"/odom": _odom_msgs(nan_at=4)}),
        [],
        "topic /odom: message 5: non-finite pose (x nan",
    ),
    (
        "truncated-mcap",
        _truncated,
        [],
        "cut: cannot be read as a rosbag2 bag (truncated or corrupt?)",
    ),
    ("corrupt-db3", _corrupt_db3, [], "bad: cannot be read as a rosbag2 bag"),
    (
        "cmd-absent",
        lambda r: _bag(r, "run", {"/odom": _odom_msgs()}),
        ["cmd=/cmd"],
        "no topic '/cmd' (--cmd-topic); the bag has: /odom (nav_msgs/msg/Odometry",
    ),
    (
        "cmd-joint-state-without-radius",
        lambda r: _with_odom(r, _joint_states(r)),
        ["cmd=/joint_states"],
        "topic /joint_states: sensor_msgs/msg/JointState velocities are in rad/s: set robot.wh",
    ),
    (
        "reference-path-unstamped",
        lambda r: _with_odom(r, _plan(r)),
        ["reference=/plan"],
        "topic /plan: every pose stamp is zero: a log's reference needs times",
    ),
]


@pytest.mark.parametrize(
    ("build", "topics", "needle"),
    [c[1:] for c in BAG_LOG_CASES],
    ids=[c[0] for c in BAG_LOG_CASES],
)
@pytest.mark.parametrize("command", ["score", "compare"])
def test_bad_bag_logs_are_refused_in_one_line(workdir, capsys, build, topics, needle, command):
    name = build(workdir)
    if command == "score":
        flags = [
            f"--{t.partition('=')[0].replace('_', '-')}-topic={t.partition('=')[2]}" for t in topics
        ]
        argv = ["score", name, "--config", "paper.yaml", *flags]
    else:
        flags = [a for t in topics for a in ("--log-topic", t)]
        argv = ["compare", "paper.yaml", "--runs", "1", "--no-plots", "--include-log", name, *flags]
    _check(workdir, capsys, argv, 2, needle)


def _rosbag_yaml(root: Path, bag: str, **trajectory) -> str:
    data = {**paper_data(), "trajectory": {"kind": "rosbag", "path": bag, **trajectory}}
    _materialise(root, {"c.yaml": data})
    return "c.yaml"


BAG_REFERENCE_CASES = [
    ("missing", lambda r: _rosbag_yaml(r, "nope", topic="/odom"), "nope: no such bag"),
    (
        "topic-absent",
        lambda r: _rosbag_yaml(r, _pose_only(r), topic="/odom"),
        "no topic '/odom' (trajectory.topic); the bag has: /pose (geometry_msgs/msg/PoseStamped",
    ),
    (
        "type-cannot-serve",
        lambda r: _rosbag_yaml(r, _strings(r), topic="/odom"),
        "which cannot serve as a reference (trajectory.topic)",
    ),
    (
        "joint-absent",
        lambda r: _rosbag_yaml(r, _joint_states(r), topic="/joint_states", joints=["r", "l"]),
        "message 1: no joint 'r' (trajectory.joints); its joints: r_wheel, l_wheel",
    ),
    (
        "joint-state-without-radius",
        lambda r: _rosbag_yaml(r, _joint_states(r), topic="/joint_states"),
        "velocities are in rad/s: set robot.wheel_radius [m]",
    ),
    (
        "path-unstamped",
        lambda r: _rosbag_yaml(r, _plan(r), topic="/plan"),
        "every pose stamp is zero: set trajectory.speed [m/s]",
    ),
    (
        "speed-not-a-path",
        lambda r: _rosbag_yaml(r, _pose_only(r), topic="/pose", speed=1.0),
        "trajectory.speed times a nav_msgs/msg/Path",
    ),
    (
        "window-too-long",
        lambda r: _rosbag_yaml(r, _pose_only(r), topic="/pose", start=0.5, duration=5.0),
        "trajectory.start + duration = 5.5 s is longer than the topic covers (0.9 s)",
    ),
    (
        "few-poses",
        lambda r: _rosbag_yaml(r, _bag(r, "few", {"/odom": _odom_msgs(3)}), topic="/odom"),
        "topic /odom: 3 messages, at least 4 are required",
    ),
    ("truncated-mcap", lambda r: _rosbag_yaml(r, _truncated(r), topic="/odom"), "cannot be read"),
]


@pytest.mark.parametrize(
    ("build", "needle"),
    [c[1:] for c in BAG_REFERENCE_CASES],
    ids=[c[0] for c in BAG_REFERENCE_CASES],
)
@pytest.mark.parametrize("command", ["compare", "sim"])
def test_bad_bag_references_are_refused_in_one_line(workdir, capsys, build, needle, command):
    config = build(workdir)
    _check(workdir, capsys, [command, config, "--no-plots"], 2, needle)


def test_topics_for_a_csv_log_and_a_bad_log_topic_are_refused(workdir, capsys):
    _materialise(workdir, {"log.csv": _log()})
    argv = ["score", "log.csv", "--config", "paper.yaml", "--pose-topic", "/odom"]
    _check(workdir, capsys, argv, 2, "log.csv: topics (pose) are for a ROS 2 bag")
    argv = ["compare", "paper.yaml", "--no-plots", "--include-log", "log.csv"]
    _check(workdir, capsys, [*argv, "--log-topic", "pose"], 2, "expected ROLE=TOPIC")
    _check(workdir, capsys, [*argv, "--log-topic", "cmd=/a", "--log-topic", "cmd=/b"], 2, "twice")


# ------------------------------------------------------------------- 13. seeds (issue 36)

#: Every command that takes --seed, with arguments that would otherwise run it.
SEED_COMMANDS = {
    "compare": ["compare", "paper.yaml", "--runs", "1", "--no-plots", "--no-html"],
    "sim": ["sim", "paper.yaml", "--no-plots", "--no-html"],
    "margins": ["margins", "paper.yaml", "--runs", "1", "--no-plots", "--out", "out/margins"],
    "sweep": ["sweep", "paper.yaml", "--compare", "--grid", "design.R.0=5", "--scheduler", "none"],
    "robustness": ["robustness", "paper.yaml", "--runs", "1"],
}
SEED_WORDS = "expected an integer in [0, 2^64); found"


@pytest.mark.parametrize("seed", [str(2**64), str(2**70), "-1"], ids=["2^64", "2^70", "-1"])
@pytest.mark.parametrize("command", list(SEED_COMMANDS))
def test_a_seed_outside_64_bits_is_refused_in_the_same_words_by_every_command(
    workdir, capsys, command, seed
):
    argv = [*SEED_COMMANDS[command], "--seed", seed]
    line = _check(workdir, capsys, argv, 2, f"--seed: {SEED_WORDS} {seed}")
    assert line == f"slipbench: error: --seed: {SEED_WORDS} {seed}\n"


@pytest.mark.parametrize("seed", [str(2**64), "-1"], ids=["2^64", "-1"])
@pytest.mark.parametrize("command", ["compare", "sim", "margins", "sweep"])
def test_simulation_seed_outside_64_bits_is_refused_in_the_same_words(
    workdir, capsys, command, seed
):
    argv = [*SEED_COMMANDS[command], "--set", f"simulation.seed={seed}"]
    _check(workdir, capsys, argv, 2, f"paper.yaml: simulation.seed: {SEED_WORDS} {seed}")


def test_the_largest_seed_is_accepted(workdir):
    from slipbench.config import load_config

    assert load_config("paper.yaml", [f"simulation.seed={2**64 - 1}"]).simulation.seed == 2**64 - 1
    assert main(["compare", "paper.yaml", "--runs", "1", "--no-plots", "--no-html",
                 "--controllers", "canudas", "--seed", str(2**64 - 1)]) == 0  # fmt: skip


@pytest.mark.parametrize("call", ["compare", "simulate", "margins", "sweep", "robustness"])
def test_the_api_refuses_the_same_seeds_in_the_same_words(workdir, call):
    import slipbench
    import slipbench.api
    from slipbench.errors import UsageError

    before = tree(workdir)
    calls = {
        "compare": lambda s: slipbench.compare("paper.yaml", seed=s, runs=1),
        "simulate": lambda s: slipbench.simulate("paper.yaml", seed=s),
        "margins": lambda s: slipbench.margins("paper.yaml", seed=s, runs=1),
        "sweep": lambda s: slipbench.sweep(
            "paper.yaml", {"design.R.0": [5]}, compare=True, seed=s, scheduler="none"
        ),
        "robustness": lambda s: slipbench.api.robustness(["paper.yaml"], 1, s),
    }
    for seed in (2**64, -1, 1.0, True):
        with pytest.raises(UsageError) as info:
            calls[call](seed)
        assert str(info.value) == f"seed: {SEED_WORDS} {seed!r}"
    assert tree(workdir) == before
