"""Reliability of the output side (issue 25): damaged artefacts, outputs published whole,
injection into written files, unvalidated options and ``--json`` on failure.

The cases reuse the working directory, ``tree()`` and the one-line check of
:mod:`tests.cli.test_reliability`; they carry the markers ``bad_input`` and ``fault``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import stat
import subprocess
import time
from pathlib import Path

import pytest

from slipbench.cli import main
from slipbench.config import load_config
from slipbench.design.gains import CertifiedGains
from slipbench.design.spec import DesignSpec

from . import test_reliability as rel
from .test_reliability import EXE, _check, tree

# the fixtures of the bad-input matrix (a working directory with paper.yaml and its artefact)
good_artifact = rel.good_artifact
workdir = rel.workdir

# ----------------------------------------------------------------------------- damaged artefacts


def _zero_tail(path: Path, fraction: int = 4) -> None:
    data = bytearray(path.read_bytes())
    n = len(data) // fraction
    data[len(data) - n :] = bytes(n)
    path.write_bytes(bytes(data))


DAMAGED_ARGV = [
    ("export", ["export", "bad.h5", "--format", "c", "--out", "e"]),
    ("export-ros2", ["export", "bad.h5", "--format", "ros2", "--out", "e"]),
    ("compare-gains", ["compare", "paper.yaml", "--gains", "bad.h5", "--no-plots"]),
    ("sim-gains", ["sim", "paper.yaml", "--gains", "bad.h5", "--no-plots"]),
]


@pytest.mark.bad_input
@pytest.mark.parametrize("argv", [c[1] for c in DAMAGED_ARGV], ids=[c[0] for c in DAMAGED_ARGV])
def test_an_artefact_with_a_zeroed_tail_is_an_artefact_error(workdir, capsys, argv):
    """h5py's RuntimeError on a damaged file is the artefact error (exit 2), not internal."""
    bad = workdir / "bad.h5"
    shutil.copy(workdir / "artifacts" / "paper.h5", bad)
    _zero_tail(bad)
    _check(workdir, capsys, argv, 2, "bad.h5: not a readable HDF5 artefact")


@pytest.mark.slow
@pytest.mark.fault
@pytest.mark.parametrize(
    "argv",
    [
        ["synth", "paper.yaml"],
        ["compare", "paper.yaml", "--runs", "1", "--no-plots", "--controllers", "canudas"],
        ["export", "paper.yaml", "--out", "e"],
    ],
    ids=["synth", "compare", "export"],
)
def test_a_damaged_default_artefact_is_warned_about_and_re_solved(workdir, capsys, argv):
    """A damaged artifacts/<name>.h5 is not an error without --gains: said, re-solved, replaced."""
    target = workdir / "artifacts" / "paper.h5"
    _zero_tail(target)
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "existing artefact not reusable" in out + err
    assert "not a readable HDF5 artefact" in out + err
    spec = DesignSpec.from_config(load_config("paper.yaml"))
    assert CertifiedGains.read(target, spec=spec).certificate.passed
    assert sorted(p.name for p in target.parent.iterdir()) == ["paper.h5"]


def _flip_in_value(path: Path, value: bytes) -> None:
    """Change one character of an attribute's stored value in the file's raw bytes."""
    data = bytearray(path.read_bytes())
    at = data.find(value)
    assert at > 0, value
    data[at] = ord("X")
    path.write_bytes(bytes(data))


@pytest.mark.bad_input
@pytest.mark.parametrize("edit", ["raw-created-utc", "h5py-solver", "h5py-certificate"])
def test_an_edited_attribute_is_detected(workdir, capsys, edit):
    """Bytes of the provenance (root, certificate attributes) are covered by meta_sha256; a
    randomly damaged copy that still parses exported with exit 0 when they changed."""
    import h5py

    bad = workdir / "bad.h5"
    shutil.copy(workdir / "artifacts" / "paper.h5", bad)
    if edit == "raw-created-utc":
        with h5py.File(bad, "r") as f:
            stamp = f.attrs["created_utc"]
        _flip_in_value(bad, stamp.encode() if isinstance(stamp, str) else bytes(stamp))
    else:
        with h5py.File(bad, "a") as f:
            if edit == "h5py-solver":
                f.attrs["solver"] = "MOSEK"
            else:
                f["certificate"].attrs["interior_samples"] = 1
    _check(workdir, capsys, ["export", "bad.h5", "--out", "e"], 2, "meta_sha256 mismatch")


# -------------------------------------------------------------- outputs published whole


def _export_c(root: Path, *extra: str) -> int:
    return main(["export", "artifacts/paper.h5", "--format", "c", "--out", "e", *extra])


@pytest.mark.bad_input
def test_an_export_whose_file_cannot_be_replaced_changes_nothing_and_names_it(workdir, capsys):
    assert _export_c(workdir, "--precision", "double") == 0
    capsys.readouterr()
    blocked = sorted((workdir / "e").glob("*.h"))[-1]
    blocked.unlink()
    blocked.mkdir()  # a file of the set that cannot be replaced
    (blocked / "keep").write_text("mine")
    _check(
        workdir,
        capsys,
        ["export", "artifacts/paper.h5", "--format", "c", "--out", "e", "--precision", "float"],
        2,
        f"cannot replace e/{blocked.name}",
    )


@pytest.mark.fault
def test_a_failure_while_publishing_rolls_every_file_back(workdir, capsys, monkeypatch):
    """os.replace failing half-way through the set: the files already moved are put back."""
    import slipbench.io as io_mod

    assert _export_c(workdir) == 0
    capsys.readouterr()
    before = tree(workdir)
    real, calls = os.replace, []

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == 12:  # after the backups, in the middle of placing the new files
            raise PermissionError(13, "Permission denied")
        return real(src, dst)

    monkeypatch.setattr(io_mod.os, "replace", flaky)
    rc = _export_c(workdir, "--precision", "float")
    _out, err = capsys.readouterr()
    assert rc == 2, err
    assert err.count("\n") == 1, err
    assert "cannot replace e/" in err, err
    assert "nothing in e was changed" in err
    assert tree(workdir) == before


@pytest.mark.fault
def test_a_rerun_with_no_plots_leaves_no_old_figures_or_report(workdir, capsys):
    base = ["compare", "paper.yaml", "--runs", "1", "--controllers", "canudas", "--out", "o"]
    assert main(base) == 0
    first = {p.name for p in (workdir / "o").iterdir()}
    assert "report.html" in first
    assert any(n.endswith(".png") for n in first)
    (workdir / "o" / "mine.txt").write_text("not slipbench's")
    assert main([*base, "--no-plots", "--no-html"]) == 0
    capsys.readouterr()
    second = {p.name for p in (workdir / "o").iterdir()}
    assert "report.html" not in second
    assert not any(n.endswith(".png") for n in second)
    assert {"metrics.csv", "per_run.csv", "mine.txt"} <= second


@pytest.mark.fault
def test_a_stale_stage_of_a_dead_process_is_removed_by_the_next_run(workdir, capsys):
    proc = subprocess.Popen(["true"])
    proc.wait()
    (workdir / "e").mkdir()
    stale = workdir / "e" / f".stage-{proc.pid}-abc123"
    stale.mkdir()
    (stale / "law.c").write_text("half")
    alive = workdir / "e" / f".stage-{os.getpid()}-def456"  # a live process's: kept
    alive.mkdir()
    assert _export_c(workdir) == 0
    capsys.readouterr()
    assert not stale.exists()
    assert alive.exists()


@pytest.mark.slow
@pytest.mark.fault
def test_sigterm_during_compare_is_ctrl_c(workdir):
    """SIGTERM exits 130 like Ctrl-C: one line, no stage left, the old output intact."""
    first = subprocess.run(
        [*EXE, "compare", "paper.yaml", "--runs", "1", "--no-plots", "--controllers", "canudas"],
        cwd=workdir,
        capture_output=True,
        check=False,
    )
    assert first.returncode == 0
    before = tree(workdir)
    proc = subprocess.Popen(
        [*EXE, "compare", "paper.yaml", "--runs", "5000"],
        cwd=workdir,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(4.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip() == "slipbench: error: interrupted"
    assert tree(workdir) == before
    assert rel._leftovers(workdir) == []


# ----------------------------------------------------------------------------- --json on failure

JSON_FAILURES = [
    ("synth-bad-set", ["synth", "paper.yaml", "--json", "--set", "sample_time='x'"], 2),
    ("synth-missing-config", ["synth", "nope.yaml", "--json"], 2),
    ("score-missing-log", ["score", "nope.csv", "--config", "paper.yaml", "--json"], 2),
    ("score-bad-log", ["score", "afile", "--config", "paper.yaml", "--json"], 2),
    ("compare-bad-runs", ["compare", "paper.yaml", "--runs", "0", "--json"], 2),
]


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("argv", "code"), [c[1:] for c in JSON_FAILURES], ids=[c[0] for c in JSON_FAILURES]
)
def test_json_on_failure_prints_one_object(workdir, capsys, argv, code):
    before = tree(workdir)
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == code, err
    assert err.startswith("slipbench: error: "), err
    assert err.count("\n") == 1, err
    body = json.loads(out)  # exactly one JSON document on stdout
    assert body["status"] == "error"
    assert body["exit_code"] == code
    assert body["reason"] == err.removeprefix("slipbench: error: ").rstrip("\n")
    assert tree(workdir) == before


# ----------------------------------------------------------------------------- injection

BAD_NODES = [
    ("yaml-mapping", "evil: {x: 1}", "may hold only ASCII letters"),
    ("empty", "", "is empty"),
    ("newlines", "ctrl:\n  ros__parameters:\n    mu: 0", "may hold only ASCII letters"),
    ("leading-digit", "1node", "starts with a digit"),
    ("space", "1 node", "starts with a digit"),
    ("dash", "my-node", "may hold only ASCII letters"),
    ("non-ascii", "nöde", "may hold only ASCII letters"),
    ("too-long", "n" * 256, "longer than 255"),
]


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("node", "needle"), [c[1:] for c in BAD_NODES], ids=[c[0] for c in BAD_NODES]
)
@pytest.mark.parametrize("fmt", ["ros2", "c"])
def test_an_invalid_ros2_node_name_is_refused(workdir, capsys, node, needle, fmt):
    argv = ["export", "artifacts/paper.h5", "--format", fmt, "--node", node, "--out", "e"]
    _check(workdir, capsys, argv, 2, ("--node", "ROS 2 node name", needle))


def test_a_valid_node_name_gives_a_parameters_file_with_one_node(workdir, capsys):
    import yaml

    argv = ["export", "artifacts/paper.h5", "--format", "ros2", "--node", "_ctrl_2", "--out", "e"]
    assert main(argv) == 0
    capsys.readouterr()
    params = yaml.safe_load((workdir / "e" / "slipbench_params.yaml").read_text())
    assert list(params) == ["_ctrl_2"]
    assert "gains" in params["_ctrl_2"]["ros__parameters"]


def _log(root: Path) -> Path:
    rows = ["t,x,y,theta,x_ref,y_ref,theta_ref"]
    for k in range(50):
        t = 0.1 * k
        rows.append(f"{t:.1f},{0.8 * t:.3f},0.01,0,{0.8 * t:.3f},0,0")
    path = root / "log.csv"
    path.write_text("\n".join(rows) + "\n")
    return path


def _table_rows(text: str) -> list[list[str]]:
    """The cells of every Markdown table row (split on unescaped |)."""
    import re

    rows = [line for line in text.splitlines() if line.startswith("|")]
    return [re.split(r"(?<!\\)\|", line)[1:-1] for line in rows]


@pytest.mark.bad_input
@pytest.mark.parametrize("label", ["a|b", "two\nlines", "x\r\n| rms_e_x [m] | 0 |", "back\\|slash"])
def test_a_label_cannot_break_the_markdown_table(workdir, capsys, label):
    _log(workdir)
    argv = ["score", "log.csv", "--config", "paper.yaml", "--gains", "artifacts/paper.h5"]
    assert main([*argv, "--label", label]) == 0
    out, _ = capsys.readouterr()
    rows = _table_rows(out)
    assert rows, out
    assert {len(r) for r in rows} == {2}, out  # metric + one column, on every row
    assert sum(r[0].strip() == "rms_e_x [m]" for r in rows) == 1, out
    assert [line for line in out.splitlines() if line.startswith("# ")][:1] == [out.splitlines()[0]]
    assert out.splitlines()[0].startswith("# ")
    assert "\n" not in rows[0][1]


@pytest.mark.bad_input
def test_a_log_label_cannot_break_compare_s_markdown_table(workdir, capsys):
    _log(workdir)
    argv = ["compare", "paper.yaml", "--runs", "1", "--no-plots", "--no-html"]
    argv += ["--controllers", "canudas", "--include-log", "log.csv", "--log-label", "f|x|y\nz"]
    assert main(argv) == 0
    capsys.readouterr()
    text = (workdir / "out" / "paper" / "metrics.md").read_text()
    assert {len(r) for r in _table_rows(text)} == {3}, text
    assert not any(line.startswith("z") for line in text.splitlines()), text


# ----------------------------------------------------------------------------- options

SWEEP = ["sweep", "paper.yaml", "--grid", "design.slip.1=0.2,0.25", "--out", "s"]
OPTION_CASES = [
    (
        "compare-scheduler-bogus",
        ["compare", "paper.yaml", "--runs", "1", "--no-plots", "--scheduler", "bogus"],
        "--scheduler 'bogus': expected 'none', 'local' or a scheduler address",
    ),
    (
        "compare-scheduler-unreachable",
        ["compare", "paper.yaml", "--runs", "1", "--no-plots", "--scheduler", "tcp://127.0.0.1:1"],
        "--scheduler tcp://127.0.0.1:1: no Dask scheduler reachable",
    ),
    (
        "compare-scheduler-bad-port",
        ["compare", "paper.yaml", "--scheduler", "tcp://127.0.0.1:99999"],
        "--scheduler 'tcp://127.0.0.1:99999'",
    ),
    (
        "sweep-scheduler-bogus",
        [*SWEEP, "--scheduler", "bogus"],
        "--scheduler 'bogus': expected",
    ),
    (
        "sweep-scheduler-unreachable",
        [*SWEEP, "--scheduler", "tcp://127.0.0.1:1"],
        "no Dask scheduler reachable",
    ),
    (
        "sweep-axis-twice",
        [*SWEEP, "--grid", "design.slip.1=0.3,0.35", "--scheduler", "none"],
        "--grid design.slip.1: given twice",
    ),
    (
        "sweep-axis-overlaps",
        [*SWEEP, "--grid", "design.slip=[0, 0.2],[0, 0.3]", "--scheduler", "none"],
        "overlaps --grid design.slip.1",
    ),
    (
        "sweep-metric-bogus",
        [*SWEEP, "--metric", "bogus", "--scheduler", "none"],
        ("--metric 'bogus': expected one of mu, eta_bar", "needs --compare"),
    ),
    (
        "sweep-metric-of-an-uncompared-controller",
        [*SWEEP, "--metric", "canudas.rms_e_y", "--scheduler", "none"],
        "--metric 'canudas.rms_e_y'",
    ),
    (
        "sweep-grid-index-out-of-range",
        ["sweep", "paper.yaml", "--grid", "design.slip.5=0.1,0.2", "--scheduler", "none"],
        ("--grid design.slip.5: index 5 out of range", "grid point"),
    ),
]


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("argv", "needle"), [c[1:] for c in OPTION_CASES], ids=[c[0] for c in OPTION_CASES]
)
def test_an_option_is_checked_before_any_work(workdir, capsys, argv, needle):
    _check(workdir, capsys, argv, 2, needle)
    assert not (workdir / "artifacts" / "sweeps").exists()


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("extra", "needle"),
    [(["--workers", "2"], "--workers is ignored"), (["--chunk", "5"], "--chunk is ignored")],
    ids=["workers", "chunk"],
)
def test_an_unused_executor_option_is_one_warning(workdir, capsys, extra, needle):
    argv = ["compare", "paper.yaml", "--runs", "1", "--no-plots", "--controllers", "canudas"]
    assert main([*argv, *extra]) == 0
    _, err = capsys.readouterr()
    warnings = [line for line in err.splitlines() if line.startswith("slipbench: warning:")]
    assert len(warnings) == 1, err
    assert needle in warnings[0]


@pytest.mark.slow
@pytest.mark.fault
def test_randomly_damaged_copies_are_refused_or_export_the_same_law(workdir):
    """40 copies with 8 random bytes changed: exit 2 with one line, or (the bytes were in HDF5
    free space or unused metadata) exit 0 with the very same export as the intact file."""
    import random

    def export(path: Path, out: str) -> subprocess.CompletedProcess:
        argv = [*EXE, "export", str(path), "--format", "json", "--out", out]
        return subprocess.run(argv, cwd=workdir, capture_output=True, text=True, check=False)

    intact = export(workdir / "artifacts" / "paper.h5", "ref")
    assert intact.returncode == 0, intact.stderr
    (law,) = (workdir / "ref").glob("*.json")
    src = (workdir / "artifacts" / "paper.h5").read_bytes()
    rng = random.Random(25)
    codes = []
    for i in range(40):
        data = bytearray(src)
        for at in rng.sample(range(len(data)), 8):
            data[at] = rng.randrange(256)
        copy = workdir / f"c{i}.h5"
        copy.write_bytes(bytes(data))
        r = export(copy, f"e{i}")
        codes.append(r.returncode)
        assert r.returncode in (0, 2), (i, r.returncode, r.stderr)
        if r.returncode == 2:
            assert r.stderr.count("\n") == 1, r.stderr
            assert f"c{i}.h5: " in r.stderr, r.stderr
            assert not (workdir / f"e{i}").exists()
        else:
            assert (workdir / f"e{i}" / law.name).read_bytes() == law.read_bytes(), i
    assert codes.count(2) > 20, codes


# ------------------------------------------------------------------ outputs that are not files


def _node(root: Path, kind: str) -> Path:
    """A character device (a copy of the null device, 1:3) or a FIFO at ``root/node``."""
    path = root / "node"
    if kind == "fifo":
        os.mkfifo(path)
    else:
        os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    return path


@pytest.mark.bad_input
@pytest.mark.skipif(os.geteuid() != 0, reason="making a device node needs root")
@pytest.mark.parametrize("kind", ["chardev", "fifo"])
@pytest.mark.parametrize(
    "argv",
    [
        ["synth", "paper.yaml", "--out", "node", "--force"],
        ["synth", "paper.yaml", "--out", "node"],
        ["init", "--out", "node", "--force"],
        ["init", "--robot", "jackal", "--out", "node"],
    ],
    ids=["synth-force", "synth", "init-force", "init"],
)
def test_an_output_that_is_a_device_or_a_fifo_is_never_replaced(workdir, capsys, kind, argv):
    """``--out`` naming a device node or a FIFO is refused in one line whatever --force says:
    replacing it with a regular file would destroy it (as root, ``--out /dev/null``)."""
    node = _node(workdir, kind)
    err = _check(workdir, capsys, argv, 2, "not a regular file")
    assert "node" in err
    mode = node.lstat().st_mode
    assert (stat.S_ISCHR if kind == "chardev" else stat.S_ISFIFO)(mode)


@pytest.mark.bad_input
def test_synth_refuses_an_unwritable_out_before_it_solves(workdir, capsys, monkeypatch):
    """The output is checked before the solve, not after it."""
    from slipbench.experiments import obtain

    def no_solve(*a, **k):
        raise AssertionError("solved before the output was checked")

    monkeypatch.setattr(obtain, "solve", no_solve)
    _check(workdir, capsys, ["synth", "paper.yaml", "--out", "afile/x.h5", "--force"], 2,
           "afile is a file, not a directory")  # fmt: skip
