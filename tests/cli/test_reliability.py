"""Reliability: the bad-input matrix over the CLI, faults, and a property test of synth.

Every bad input must give one line on stderr naming the problem, exit 2 or 3, no traceback,
and leave every file in the working directory as it was.  The tests carry the markers
``bad_input`` and ``fault``; the run's summary counts them (see conftest.py).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from slipbench.cli import main
from slipbench.config import load_config
from slipbench.design.artifact import data_sha256, meta_sha256
from slipbench.design.gains import CertifiedGains
from slipbench.design.spec import DesignSpec
from slipbench.errors import DesignError
from slipbench.experiments.obtain import ensure_gains
from slipbench.experiments.prepare import prepare

from ..conftest import PAPER_YAML

EXE = [sys.executable, "-m", "slipbench"]


@pytest.fixture(scope="module")
def good_artifact(tmp_path_factory):
    path = tmp_path_factory.mktemp("gains") / "paper.h5"
    ensure_gains(prepare(load_config(PAPER_YAML), closed_loop=False), path)
    return path


@pytest.fixture
def workdir(workdir, good_artifact):
    """The shared working directory, with paper.yaml at its top, a valid artefact, a file and
    a directory to point bad paths at."""
    tmp_path = workdir
    shutil.copy(PAPER_YAML, tmp_path / "paper.yaml")
    (tmp_path / "artifacts").mkdir()
    shutil.copy(good_artifact, tmp_path / "artifacts" / "paper.h5")
    (tmp_path / "afile").write_text("")
    (tmp_path / "adir").mkdir()
    return tmp_path


#: Files above this size are identified by size, inode and mtime instead of a hash of their
#: content (an 8 GiB sparse file took a minute to hash, though the tool never reads it).
HASH_LIMIT = 64 * 2**20


def tree(root: Path) -> dict[str, str]:
    """Every file and directory under root with a hash of its content (a FIFO is listed,
    never read: reading it would block; a large file by its size, inode and mtime)."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_dir() or p.is_fifo():
            out[rel] = "dir" if p.is_dir() else "fifo"
            continue
        st = p.stat()
        if st.st_size > HASH_LIMIT:
            out[rel] = f"size {st.st_size}, inode {st.st_ino}, mtime_ns {st.st_mtime_ns}"
        else:
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def paper_data() -> dict:
    return yaml.safe_load(PAPER_YAML.read_text())


def with_key(path: str, value) -> dict:
    data = paper_data()
    node = data
    parts = path.split(".")
    for p in parts[:-1]:
        node = node[p]
    node[parts[-1]] = value
    return data


# ----------------------------------------------------------------------------- the matrix
# (id, files to create {name: text | dict (dumped as YAML)}, argv, exit code, needle in stderr)

FILES_AND_ARGS = [
    (
        "malformed-yaml",
        {"c.yaml": "name: [paper\nrobot: {"},
        ["synth", "c.yaml"],
        2,
        "malformed YAML at line",
    ),
    ("empty-file", {"c.yaml": ""}, ["synth", "c.yaml"], 2, "empty file"),
    ("missing-file", {}, ["synth", "nope.yaml"], 2, "no such file"),
    ("directory", {}, ["synth", "adir"], 2, "is a directory"),
    ("top-level-list", {"c.yaml": "- 1\n- 2\n"}, ["synth", "c.yaml"], 2, "top level"),
    (
        "duplicate-key",
        {"c.yaml": PAPER_YAML.read_text() + "name: again\n"},
        ["synth", "c.yaml"],
        2,
        "duplicate key 'name'",
    ),
]

UNKNOWN_KEY_LEVELS = [
    "",
    "robot.",
    "design.",
    "trajectory.",
    "simulation.",
    "simulation.slip.",
    "simulation.noise.",
    "controllers.",
    "controllers.canudas.",
    "controllers.adaptive.",
    "controllers.ltv_unicycle.",
    "controllers.lmi_fixed.",
]

NUMERIC_KEYS = [
    "robot.wheel_base",
    "robot.max_wheel_speed",
    "sample_time",
    "design.wheel_speed_ref.0",
    "design.slip.1",
    "design.error_max.2",
    "design.performance_box.0",
    "design.Q.1",
    "design.R.0",
    "trajectory.duration",
    "trajectory.period_left",
    "simulation.initial_error.0",
    "simulation.noise.position_std",
    "simulation.noise.slip_std",
    "simulation.divergence_limit",
    "simulation.slip.period_right",
    "controllers.canudas.zeta",
    "controllers.slip_compensated.beta",
    "controllers.ltv_unicycle.q_tolerance.1",
    "controllers.ltv_slip_compensated.r_effort.0",
    "robot.min_wheel_speed",
]

SET_CASES = [
    # (id, --set items, command, exit, needle)
    (
        "wrong-type-string",
        ["sample_time='fast'"],
        "synth",
        2,
        "sample_time: expected a valid number",
    ),
    ("wrong-type-list", ["robot.wheel_base=[0.5]"], "synth", 2, "robot.wheel_base"),
    ("wrong-type-float-for-int", ["simulation.runs=2.5"], "synth", 2, "expected a valid integer"),
    ("wrong-type-bool", ["robot.max_wheel_speed=true"], "synth", 2, "found True"),
    ("slip-lo-gt-hi", ["design.slip=[0.3, 0.1]"], "synth", 3, "design.slip: lo 0.3 > hi 0.1"),
    ("speed-lo-gt-hi", ["design.wheel_speed_ref=[1.5, 0.4]"], "synth", 3, "lo 1.5 > hi 0.4"),
    ("slip-hi-ge-1", ["design.slip=[0.1, 1.0]"], "synth", 3, "hi must be < 1"),
    ("slip-hi-gt-1", ["design.slip=[0.1, 1.5]"], "synth", 3, "hi must be < 1"),
    ("slip-lo-beyond-sane", ["design.slip=[-2e6, 0.2]"], "synth", 3, "beyond the sane range"),
    ("speed-bound-zero", ["design.wheel_speed_ref=[0, 1.5]"], "synth", 3, "lo must be > 0"),
    ("speed-bound-negative", ["design.wheel_speed_ref=[-0.4, 1.5]"], "synth", 3, "lo must be > 0"),
    ("sample-time-zero", ["sample_time=0"], "synth", 3, "sample_time must be > 0"),
    ("sample-time-negative", ["sample_time=-0.1"], "synth", 3, "sample_time must be > 0"),
    ("wheel-base-zero", ["robot.wheel_base=0"], "synth", 3, "robot.wheel_base must be > 0"),
    ("wheel-base-negative", ["robot.wheel_base=-0.5"], "synth", 3, "robot.wheel_base must be > 0"),
    ("max-speed-zero", ["robot.max_wheel_speed=0"], "synth", 3, "max_wheel_speed must be > 0"),
    ("Q-not-psd", ["design.Q=[[1,0,0],[0,-1,0],[0,0,1]]"], "synth", 3, "positive semidefinite"),
    ("Q-not-symmetric", ["design.Q=[[1,1,0],[0,1,0],[0,0,1]]"], "synth", 3, "symmetric"),
    ("R-not-pd", ["design.R=[1, 0]"], "synth", 3, "design.R must be positive definite"),
    ("R-negative", ["design.R=[[1,2],[2,1]]"], "synth", 3, "design.R must be positive definite"),
    ("Q-wrong-shape", ["design.Q=[[1,2],[3,4]]"], "synth", 2, "design.Q: expected 3 numbers"),
    ("R-wrong-shape", ["design.R=[1,2,3]"], "synth", 2, "design.R: expected 2 numbers"),
    ("Q-ragged", ["design.Q=[[1,0,0],[0,1],[0,0,1]]"], "synth", 2, "design.Q"),
    ("bound-wrong-length", ["design.slip=[0.1]"], "synth", 2, "design.slip"),
    (
        "psi-outside-box",
        ["design.performance_box=[1.2, 0.3, 0.17]"],
        "synth",
        3,
        "not inside the state box",
    ),
    ("eta-bar-negative", ["design.slip=[0.1, 0.5]"], "synth", 3, "eta_bar"),
    ("unknown-formulation", ["design.formulation=euler"], "synth", 2, "design.formulation"),
    ("unknown-input-bounds", ["design.input_bounds=lower"], "synth", 2, "design.input_bounds"),
    (
        "negative-min-wheel-speed",
        ["robot.min_wheel_speed=-0.1"],
        "synth",
        2,
        "robot.min_wheel_speed: expected greater than or equal to 0; found -0.1",
    ),
    (
        "lower-margin-not-positive",
        ["design.input_bounds=both", "robot.min_wheel_speed=0.5"],
        "synth",
        3,
        "lower margin v_ref^lo/(1 - i^lo) - robot.min_wheel_speed = 0.4/(1 - 0.1) - 0.5",
    ),
    (
        "ltv-tolerance-zero",
        ["controllers.ltv_unicycle.q_tolerance=[0, 0.125, 2.0]"],
        "compare",
        2,
        "controllers.ltv_unicycle.q_tolerance.0",
    ),
    (
        "ltv-tolerance-negative",
        ["controllers.ltv_unicycle.r_effort=[-1.0, 2.0]"],
        "compare",
        2,
        "controllers.ltv_unicycle.r_effort.0",
    ),
    (
        "ltv-tolerance-wrong-length",
        ["controllers.ltv_slip_compensated.q_tolerance=[0.1, 0.1]"],
        "compare",
        2,
        "controllers.ltv_slip_compensated.q_tolerance",
    ),
    (
        "ltv-unknown-option",
        ["controllers.ltv_unicycle={q_tolerance: [0.1, 0.1, 1], horizon: 3}"],
        "compare",
        2,
        "controllers.ltv_unicycle.horizon",
    ),
    ("unknown-engine", ["simulation.engine=gpu"], "compare", 2, "simulation.engine"),
    (
        "unknown-solver-option",
        ["design.solver_options={max_itr: 3}"],
        "synth",
        2,
        "design.solver_options.max_itr: unknown clarabel setting (did you mean max_iter",
    ),
    (
        "solver-option-wrong-type",
        ["design.solver_options={max_iter: many}"],
        "synth",
        2,
        "design.solver_options.max_iter: expected an int for clarabel; found 'many'",
    ),
    (
        "clarabel-option-for-scs",
        ["design.solver=scs", "design.solver_options={max_iter: 5}"],
        "synth",
        2,
        "unknown scs setting (did you mean max_iters",
    ),
    (
        "solver-options-not-a-mapping",
        ["design.solver_options=[1, 2]"],
        "synth",
        2,
        "design.solver_options",
    ),
    ("eta-bar-zero", ["design.slip=[0.1, 0.4]", "robot.max_wheel_speed=2.5"], "synth", 3, "<= 0"),
    (
        "trajectory-leaves-box",
        ["trajectory={kind: circle, speed: 1.4, radius: 1.0}"],
        "compare",
        2,
        "trajectory leaves the design box at t = 0.00 s",
    ),
    (
        "slip-leaves-box",
        ["simulation.slip={kind: constant, value: [0.35, 0.2]}"],
        "compare",
        2,
        "simulation.slip leaves the design box",
    ),
    (
        "unknown-trajectory-kind",
        ["trajectory.kind=spiral"],
        "compare",
        2,
        "trajectory.kind: expected one of paper, line",
    ),
    (
        "unknown-slip-kind",
        ["simulation.slip.kind=mud"],
        "compare",
        2,
        "simulation.slip.kind: expected one of",
    ),
    (
        "unknown-controller-key",
        ["controllers.pid={}"],
        "compare",
        2,
        "controllers.pid: unknown key",
    ),
    ("set-missing-key", ["design.slipp=[0, 0.1]"], "synth", 2, "design.slipp: unknown key"),
    ("set-missing-section", ["nosuch.key=1"], "synth", 2, "nosuch: unknown key"),
    ("set-unparsable", ["design.R=[5,"], "synth", 2, "not valid YAML"),
    ("set-no-equals", ["design.R"], "synth", 2, "expected dotted.key=value"),
    ("set-index-out-of-range", ["design.slip.5=0.1"], "synth", 2, "index 5 out of range"),
    ("runs-zero-in-config", ["simulation.runs=0"], "compare", 2, "simulation.runs"),
    (
        "negative-noise",
        ["simulation.noise.slip_std=-0.01"],
        "compare",
        2,
        "greater than or equal to 0",
    ),
    ("zero-duration", ["trajectory.duration=0"], "compare", 2, "trajectory.duration"),
]

ARG_CASES = [
    (
        "compare-workers-with-address",
        ["compare", "paper.yaml", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
        2,
        "--workers",
    ),
    ("compare-chunk-zero", ["compare", "paper.yaml", "--chunk", "0"], 2, "--chunk"),
    ("controllers-empty", ["compare", "paper.yaml", "--controllers", ""], 2, "name at least one"),
    ("controllers-blank", ["compare", "paper.yaml", "--controllers", " , "], 2, "at least one"),
    ("export-unknown-format", ["export", "artifacts/paper.h5", "--format", "rust"], 2, "'rust'"),
    (
        "export-prefix-digit",
        ["export", "artifacts/paper.h5", "--prefix", "1law"],
        2,
        "C identifier",
    ),
    ("export-prefix-keyword", ["export", "artifacts/paper.h5", "--prefix", "int"], 2, "C keyword"),
    ("export-prefix-dash", ["export", "artifacts/paper.h5", "--prefix", "my-law"], 2, "identifier"),
    ("export-precision", ["export", "artifacts/paper.h5", "--precision", "half"], 2, "'half'"),
    ("export-out-under-a-file", ["export", "artifacts/paper.h5", "--out", "afile/e"], 2, "afile"),
    ("export-missing-artefact", ["export", "nope.h5"], 2, "artefact not found"),
    (
        "export-set-on-artefact",
        ["export", "artifacts/paper.h5", "--set", "sample_time=0.05"],
        2,
        "--set applies to a config",
    ),
    (
        "export-infeasible-config",
        ["export", "paper.yaml", "--set", "design.slip.1=0.35", "--out", "e"],
        3,
        "infeasible",
    ),
    ("init-unknown-robot", ["init", "--robot", "roomba", "--out", "r.yaml"], 2, "--robot 'roomba'"),
    ("init-existing-file", ["init", "--out", "paper.yaml"], 2, "paper.yaml: exists already"),
    ("init-no-out", ["init"], 2, "--out"),
    ("init-out-is-a-directory", ["init", "--out", "adir", "--force"], 2, "adir"),
    ("runs-zero", ["compare", "paper.yaml", "--runs", "0"], 2, "--runs"),
    ("runs-negative", ["compare", "paper.yaml", "--runs", "-5"], 2, "--runs"),
    ("runs-not-a-number", ["compare", "paper.yaml", "--runs", "many"], 2, "--runs"),
    (
        "unknown-controller",
        ["compare", "paper.yaml", "--controllers", "canudas,pid"],
        2,
        "unknown controller 'pid'",
    ),
    (
        "sim-unknown-controller",
        ["sim", "paper.yaml", "--controller", "pid"],
        2,
        "unknown controller 'pid'",
    ),
    ("unknown-option", ["synth", "paper.yaml", "--bogus"], 2, "No such option: --bogus"),
    ("unknown-command", ["fly"], 2, "No such command"),
    (
        "synth-out-under-a-file",
        ["synth", "paper.yaml", "--out", "afile/x.h5"],
        2,
        "afile is a file, not a directory",
    ),
    (
        "synth-out-is-a-directory",
        ["synth", "paper.yaml", "--force", "--out", "adir"],
        2,
        "cannot write adir",
    ),
    (
        "compare-out-under-a-file",
        ["compare", "paper.yaml", "--out", "afile/o", "--runs", "1"],
        2,
        "afile is a file, not a directory",
    ),
    (
        "sim-out-under-a-file",
        ["sim", "paper.yaml", "--out", "afile/o"],
        2,
        "afile is a file, not a directory",
    ),
    ("gains-missing", ["compare", "paper.yaml", "--gains", "nope.h5"], 2, "artefact not found"),
    ("gains-directory", ["compare", "paper.yaml", "--gains", "adir"], 2, "is a directory"),
    ("regress-missing-store", ["regress", "--store", "adir"], 2, "no stored cases"),
]


def _materialise(root: Path, files: dict) -> None:
    for name, content in files.items():
        text = yaml.safe_dump(content) if isinstance(content, dict) else content
        (root / name).write_text(text)


def _check(root: Path, capsys, argv, code: int, needle: str | tuple[str, ...]) -> str:
    """In process: exit code, one line starting ``slipbench: error:``, the needles, no
    traceback, no Python warning, no file changed; returns the line."""
    before = tree(root)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert rc == code, (rc, err, out)
    assert err.startswith("slipbench: error: "), err
    assert err.count("\n") == 1, err
    for text in (needle,) if isinstance(needle, str) else needle:
        assert text in err, err
    assert "Traceback" not in err + out
    assert not caught, [str(w.message) for w in caught]
    assert tree(root) == before, "a bad input created or changed a file"
    return err


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("files", "argv", "code", "needle"),
    [c[1:] for c in FILES_AND_ARGS],
    ids=[c[0] for c in FILES_AND_ARGS],
)
def test_bad_file(workdir, capsys, files, argv, code, needle):
    _materialise(workdir, files)
    _check(workdir, capsys, argv, code, needle)


@pytest.mark.bad_input
@pytest.mark.parametrize("level", UNKNOWN_KEY_LEVELS, ids=lambda s: s or "top")
def test_unknown_key_at_every_level(workdir, capsys, level):
    _materialise(
        workdir, {"c.yaml": with_key(level + "bogus", 1) if level else {**paper_data(), "bogus": 1}}
    )
    _check(workdir, capsys, ["compare", "c.yaml"], 2, f"{level}bogus: unknown key")


@pytest.mark.bad_input
@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf"])
@pytest.mark.parametrize("key", NUMERIC_KEYS)
def test_nan_or_inf_in_any_number(workdir, capsys, key, value):
    _check(
        workdir,
        capsys,
        ["compare", "paper.yaml", "--set", f"{key}={value}"],
        2,
        "expected a finite number",
    )


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("sets", "command", "code", "needle"), [c[1:] for c in SET_CASES], ids=[c[0] for c in SET_CASES]
)
def test_bad_value(workdir, capsys, sets, command, code, needle):
    argv = [command, "paper.yaml", "--out" if command == "synth" else "--no-plots"]
    argv += ["artifacts/x.h5", "--no-advice"] if command == "synth" else []
    for item in sets:
        argv += ["--set", item]
    _check(workdir, capsys, argv, code, needle)


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("argv", "code", "needle"), [c[1:] for c in ARG_CASES], ids=[c[0] for c in ARG_CASES]
)
def test_bad_argument(workdir, capsys, argv, code, needle):
    _check(workdir, capsys, argv, code, needle)


def _corrupt(path: Path, how: str) -> None:
    if how == "truncated":
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 3])
    elif how == "not-hdf5":
        path.write_text("this is not HDF5\n")
    elif how == "other-schema":
        with h5py.File(path, "a") as f:
            f.attrs["schema"] = "slipbench.gains/9"
    elif how in ("edited-gains", "edited-gains-rehashed"):
        with h5py.File(path, "a") as f:
            f["gains"][6, 1, 2] = f["gains"][6, 1, 2] * 1.05  # vertex 6: (25) is tight there
            if how == "edited-gains-rehashed":
                f.attrs["data_sha256"] = data_sha256(
                    {k: f[k][()] for k in ("mu", "S", "P", "gains", "vertices")}
                )
    elif how == "missing-dataset":
        with h5py.File(path, "a") as f:
            del f["gains"]


ARTEFACT_CASES = [
    ("truncated", "not a readable HDF5"),
    ("not-hdf5", "not a readable HDF5"),
    (
        "other-schema",
        "schema 'slipbench.gains/9', expected one of slipbench.gains/1, slipbench.gains/2",
    ),
    ("edited-gains", "data_sha256 mismatch"),
    ("edited-gains-rehashed", "fail the certificate on load"),
    ("missing-dataset", "dataset 'gains' is missing"),
]


@pytest.mark.bad_input
@pytest.mark.parametrize(("how", "needle"), ARTEFACT_CASES, ids=[c[0] for c in ARTEFACT_CASES])
@pytest.mark.parametrize("command", ["compare", "sim"])
def test_bad_artefact_given_with_gains(workdir, capsys, how, needle, command):
    bad = workdir / "bad.h5"
    shutil.copy(workdir / "artifacts" / "paper.h5", bad)
    _corrupt(bad, how)
    _check(workdir, capsys, [command, "paper.yaml", "--gains", "bad.h5", "--no-plots"], 2, needle)


@pytest.mark.bad_input
@pytest.mark.parametrize(("how", "needle"), ARTEFACT_CASES, ids=[c[0] for c in ARTEFACT_CASES])
def test_a_bad_artefact_is_not_exported(workdir, capsys, how, needle):
    bad = workdir / "bad.h5"
    shutil.copy(workdir / "artifacts" / "paper.h5", bad)
    _corrupt(bad, how)
    _check(workdir, capsys, ["export", "bad.h5", "--format", "c", "--out", "e"], 2, needle)


@pytest.mark.bad_input
def test_an_artefact_whose_stored_config_was_edited_is_not_exported(workdir, capsys):
    bad = workdir / "bad.h5"
    shutil.copy(workdir / "artifacts" / "paper.h5", bad)
    with h5py.File(bad, "a") as f:
        f.attrs["config_yaml"] = f.attrs["config_yaml"].replace(
            "wheel_base: 0.5", "wheel_base: 0.6"
        )
        f.attrs["meta_sha256"] = meta_sha256(f)  # re-hashed: the config check must catch it
    _check(
        workdir, capsys, ["export", "bad.h5", "--out", "e"], 2, "does not match its config_sha256"
    )


@pytest.mark.bad_input
@pytest.mark.parametrize("command", ["compare", "sim"])
def test_an_artefact_of_another_config_given_with_gains(workdir, capsys, command):
    """Names both configs (here the same name, other hashes) and the command that fixes it."""
    _check(
        workdir,
        capsys,
        [command, "paper.yaml", "--gains", "artifacts/paper.h5", "--set", "design.R=[5, 5]"],
        2,
        (
            "artifacts/paper.h5: this artefact belongs to config 'paper' (config_sha256 ",
            "not to 'paper' (",
            "`slipbench synth paper.yaml --out artifacts/paper.h5 --force`, or drop --gains",
        ),
    )


@pytest.mark.fault
@pytest.mark.parametrize("how", [c[0] for c in ARTEFACT_CASES])
def test_a_bad_default_artefact_is_replaced_not_trusted(workdir, capsys, how):
    """Without --gains, a bad artifacts/<name>.h5 is re-solved (and said so), never used."""
    _corrupt(workdir / "artifacts" / "paper.h5", how)
    rc = main(["synth", "paper.yaml", "--out", "artifacts/paper.h5"])
    out, _ = capsys.readouterr()
    assert rc == 0
    assert "existing artefact not reusable" in out
    spec = DesignSpec.from_config(load_config("paper.yaml"))
    assert CertifiedGains.read(workdir / "artifacts" / "paper.h5", spec=spec).certificate.passed


# ----------------------------------------------------------------------------- faults


@pytest.mark.fault
def test_diverging_runs_are_stopped_counted_and_the_rest_go_on(workdir, capsys):
    rc = main(
        [
            "compare",
            "paper.yaml",
            "--runs",
            "4",
            "--no-plots",
            "--controllers",
            "canudas,adaptive",
            "--set",
            "simulation.divergence_limit=0.15",
            "--set",
            "simulation.initial_error=[0.05, -0.05, 0.02]",
            "--set",
            "trajectory.duration=20",
        ]
    )
    out, err = capsys.readouterr()
    assert rc == 0, err
    rows = {
        (r.split(",")[0], r.split(",")[1]): r.split(",")
        for r in (workdir / "out" / "paper" / "metrics.csv").read_text().splitlines()[1:]
    }
    assert float(rows[("canudas", "diverged_fraction")][2]) == 1.0
    assert rows[("canudas", "rms_e_y")][6] == "0"  # no finished run to average
    assert float(rows[("adaptive", "diverged_fraction")][2]) == 0.0
    assert np.isfinite(float(rows[("adaptive", "rms_e_y")][2]))
    assert "diverged_fraction" in out


def _start(args, cwd):
    return subprocess.Popen(
        [*EXE, *args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _leftovers(root: Path) -> list[str]:
    return [
        p.name for p in root.rglob("*") if p.name.endswith(".tmp") or p.name.startswith(".stage-")
    ]


@pytest.mark.fault
def test_ctrl_c_during_compare_exits_130_and_leaves_outputs_intact(workdir):
    first = subprocess.run(
        [*EXE, "compare", "paper.yaml", "--runs", "1", "--no-plots", "--controllers", "canudas"],
        cwd=workdir,
        capture_output=True,
        check=False,
    )
    assert first.returncode == 0
    before = tree(workdir)
    # ~20 s of work (the compiled kernel does the default 20 runs in ~2 s, before the signal)
    proc = _start(["compare", "paper.yaml", "--runs", "5000"], workdir)
    time.sleep(4.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip() == "slipbench: error: interrupted"
    assert tree(workdir) == before
    assert _leftovers(workdir) == []


@pytest.mark.fault
def test_ctrl_c_during_synth_exits_130_and_leaves_the_artefact_intact(workdir):
    target = workdir / "artifacts" / "paper.h5"
    spec = DesignSpec.from_config(load_config(workdir / "paper.yaml"))
    codes = []
    for delay in (0.35, 0.5, 0.7, 0.9, 1.1):
        before = target.read_bytes()
        proc = _start(["synth", "paper.yaml", "--force"], workdir)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        codes.append(proc.returncode)
        assert proc.returncode in (0, 130), err
        if proc.returncode == 130:
            assert target.read_bytes() == before
        assert CertifiedGains.read(target, spec=spec).certificate.passed  # old or new, never mixed
        assert _leftovers(workdir) == []
    assert 130 in codes, codes


@pytest.mark.fault
def test_two_concurrent_synths_leave_one_valid_artefact(workdir):
    target = workdir / "artifacts" / "paper.h5"
    target.unlink()
    procs = [_start(["synth", "paper.yaml", "--force"], workdir) for _ in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    spec = DesignSpec.from_config(load_config(workdir / "paper.yaml"))
    art = CertifiedGains.read(target, spec=spec)
    assert art.certificate.passed
    assert _leftovers(workdir) == []
    assert sorted(os.listdir(workdir / "artifacts")) == ["paper.h5"]


@pytest.mark.fault
def test_infeasible_design_over_the_cli_names_the_group(workdir, capsys):
    _check(
        workdir,
        capsys,
        [
            "synth",
            "paper.yaml",
            "--out",
            "artifacts/x.h5",
            "--no-advice",
            "--set",
            "design.performance_box=[0.9, 0.9, 0.5]",
        ],
        3,
        "it becomes feasible with the performance region Psi (39) shrunk 10x",
    )


# ----------------------------------------------------------------------------- property


designs = st.fixed_dictionaries(
    {
        "v_lo": st.floats(0.2, 0.8),
        "v_width": st.floats(0.05, 1.0),
        "s_lo": st.floats(0.0, 0.2),
        "s_width": st.floats(0.0, 0.25),
        "v_max": st.floats(1.5, 3.0),
        "T": st.floats(0.05, 0.2),
        "b": st.floats(0.3, 0.8),
        "q": st.lists(st.floats(0.05, 5.0), min_size=3, max_size=3),
        "r": st.lists(st.floats(0.5, 50.0), min_size=2, max_size=2),
        "psi": st.floats(0.1, 0.6),
    }
)


@pytest.mark.slow
@pytest.mark.fault
def test_random_designs_are_certified_or_cleanly_refused(tmp_path):
    """Every random design certifies (and its vertex loops are Schur) or is refused in one
    line with nothing written -- and some of them certify: a test where every example is
    refused would prove nothing about the certified path."""
    outcomes = []

    @settings(
        max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
    )
    @given(d=designs)
    def check(d):
        outcomes.append(_one_random_design(tmp_path, d))

    check()
    assert len(outcomes) >= 12
    assert "certified" in outcomes, outcomes
    assert "refused" in outcomes, outcomes  # the generator reaches the refusals too


def _one_random_design(tmp_path, d) -> str:
    data = paper_data()
    data["robot"] = {"wheel_base": d["b"], "max_wheel_speed": d["v_max"]}
    data["sample_time"] = d["T"]
    data["design"].update(
        {
            "wheel_speed_ref": [d["v_lo"], d["v_lo"] + d["v_width"]],
            "slip": [d["s_lo"], d["s_lo"] + d["s_width"]],
            "performance_box": [d["psi"] * x for x in (1.0, 1.0, 0.52)],
            "Q": d["q"],
            "R": d["r"],
        }
    )
    case = tempfile.mkdtemp(dir=tmp_path)  # tmp_path is shared by the examples
    path = Path(case) / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    cfg = load_config(path)
    out = Path(case) / "g.h5"
    try:
        outcome = ensure_gains(prepare(cfg, closed_loop=False), out, force=True)
    except DesignError as exc:  # refused, infeasible, solver failure or uncertified
        refusal = str(exc)
    else:
        refusal = None
    if refusal is not None:
        assert refusal
        assert "\n" not in refusal
        assert not out.exists()
        return "refused"
    assert outcome.gains.certificate.passed
    spec = DesignSpec.from_config(cfg)
    for gamma, K in zip(spec.vertices, outcome.gains.gains, strict=True):
        assert np.abs(np.linalg.eigvals(spec.A(gamma) + spec.B @ K)).max() < 1
    return "certified"


# ---------------------------------------------------------------------------- recorded files

GOOD_PATH = "t,x,y\n" + "".join(f"{0.1 * k:.1f},{0.1 * k:.2f},0\n" for k in range(40))
RECORDED_CASES = [
    # (id, csv text, needle); the reference file r.csv of a config with trajectory.kind csv
    ("no-header-columns", "time,a,b\n0,1,1\n1,1,1\n2,1,1\n3,1,1\n", "missing column(s) t"),
    ("missing-column", "t,x\n0,0\n1,1\n2,2\n3,3\n", "missing columns: expected t,v_r_ref,v_l_ref"),
    ("non-increasing-time", "t,x,y\n0,0,0\n1,1,0\n0.5,2,0\n3,3,0\n", "line 4: time 0.5 s"),
    ("duplicated-time", "t,x,y\n0,0,0\n1,1,0\n1,2,0\n3,3,0\n", "(duplicated time)"),
    ("non-finite-value", "t,x,y\n0,0,0\n1,nan,0\n2,2,0\n3,3,0\n", "line 3: column x: non-finite"),
    ("not-a-number", "t,x,y\n0,0,0\n1,one,0\n2,2,0\n3,3,0\n", "expected a number, found 'one'"),
    ("fewer-than-4-rows", "t,x,y\n0,0,0\n1,1,0\n2,2,0\n", "3 data rows, at least 4"),
    ("empty-csv", "# nothing\n", "empty file"),
    ("ragged-row", "t,x,y\n0,0,0\n1,1\n2,2,0\n3,3,0\n", "line 3: 2 values, the header has 3"),
    (
        "path-leaves-the-box",
        "t,x,y\n" + "".join(f"{0.1 * k:.1f},{0.3 * k:.2f},0\n" for k in range(40)),
        "trajectory leaves the design box at t = 0.00 s",
    ),
    (
        "wheels-leave-the-box",
        "t,v_r_ref,v_l_ref\n0,1,1\n1,1,1\n2,2.0,1\n3,1,1\n",
        "trajectory leaves the design box at t = 1.60 s: the reference wheel speed of the right",
    ),
    ("missing-csv", None, "r.csv: file not found"),
    (
        "duration-beyond-the-file",
        GOOD_PATH,
        "trajectory.duration 10 s is longer than",
    ),
]


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("text", "needle"), [c[1:] for c in RECORDED_CASES], ids=[c[0] for c in RECORDED_CASES]
)
def test_bad_recorded_reference(workdir, capsys, text, needle):
    traj = {"kind": "csv", "path": "r.csv"}
    if "longer than" in needle:
        traj["duration"] = 10.0
    files = {"c.yaml": {**paper_data(), "trajectory": traj}}
    if text is not None:
        files["r.csv"] = text
    _materialise(workdir, files)
    _check(workdir, capsys, ["compare", "c.yaml", "--no-plots"], 2, needle)


LOG_HEAD = "t,x,y,theta,x_ref,y_ref,theta_ref\n"
LOG_CASES = [
    (
        "log-missing-column",
        "t,x,y,theta,x_ref,y_ref\n0,0,0,0,0,0\n" * 1,
        "missing column(s) theta_ref",
    ),
    ("log-too-short", LOG_HEAD + "0,0,0,0,0,0,0\n1,1,0,0,1,0,0\n", "2 data rows, at least 4"),
    (
        "log-non-finite",
        LOG_HEAD + "0,0,0,0,0,0,0\n1,1,0,inf,1,0,0\n2,2,0,0,2,0,0\n3,3,0,0,3,0,0\n",
        "line 3: column theta: non-finite value inf",
    ),
    (
        "log-time-backwards",
        LOG_HEAD + "0,0,0,0,0,0,0\n2,1,0,0,1,0,0\n1,2,0,0,2,0,0\n3,3,0,0,3,0,0\n",
        "(decreasing time)",
    ),
]


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("text", "needle"), [c[1:] for c in LOG_CASES], ids=[c[0] for c in LOG_CASES]
)
@pytest.mark.parametrize("command", ["score", "compare"])
def test_bad_log(workdir, capsys, text, needle, command):
    _materialise(workdir, {"log.csv": text})
    argv = (
        ["score", "log.csv", "--config", "paper.yaml"]
        if command == "score"
        else ["compare", "paper.yaml", "--runs", "1", "--no-plots", "--include-log", "log.csv"]
    )
    _check(workdir, capsys, argv, 2, needle)
