"""A command imports only what it uses, and figures drawn in worker processes are the files
drawn in one (issue 23: a compare of 1000 runs in 2 s, whole process)."""

from __future__ import annotations

import ast
import os
import sys
from pathlib import Path

import pytest

from slipbench.io import atomic_path

from ..conftest import ROOT, run_child

#: Runs the CLI on argv in a fresh interpreter through the console script's entry (so with
#: its environment defaults) and reports, on the last line of stderr, the top-level packages
#: this process imported (scipy's subpackages by name) and how many processes it forked.
_PROBE = """
import os
import sys

forks = []
os.register_at_fork(before=lambda: forks.append(1))
from slipbench._entry import run

try:
    run()
finally:
    mods = {m.split(".")[0] for m in sys.modules}
    mods |= {".".join(m.split(".")[:2]) for m in sys.modules if m.startswith("scipy.")}
    sys.stderr.write(f"\\nPROBE {sorted(mods)} {len(forks)}\\n")
"""


def _probe(args: list[str], cwd: Path) -> tuple[set[str], int, str]:
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    env["PYTHONPATH"] = str(ROOT)
    proc = run_child(
        [sys.executable, "-c", _PROBE, *args],
        cwd=cwd,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert line.startswith("PROBE "), proc.stderr
    mods, forks = line[len("PROBE ") :].rsplit(" ", 1)
    return set(ast.literal_eval(mods)), int(forks), proc.stdout


@pytest.fixture
def gains_file(workdir, paper_gains):
    return paper_gains.save(workdir / "g.h5")


SHORT = ["--set", "trajectory.duration=6", "--runs", "3", "--controllers", "canudas,ltv_unicycle"]


# a whole compare with figure workers (~23 s quiet): second tier; the first keeps
# test_figures_drawn_in_workers_are_the_files_drawn_here
@pytest.mark.slow
def test_compare_draws_its_figures_in_workers_without_matplotlib_here(workdir, gains_file):
    cmd = ["compare", "configs/paper.yaml", *SHORT, "--gains", str(gains_file), "--out", "o"]
    mods, forks, _ = _probe(cmd, workdir)
    assert forks == 2  # the console script's process is single-threaded: two workers
    assert "matplotlib" not in mods  # the workers drew the figures
    assert "PIL" not in mods
    assert "scipy.interpolate" not in mods  # the LTV spline is built without it
    assert "scipy.optimize" not in mods
    assert "cvxpy" not in mods  # the gains were read, not solved
    for name in ("xy", "slip", "errors", "inputs", "ellipsoid"):
        assert (workdir / "o" / f"{name}.png").stat().st_size > 1000
    html = (workdir / "o" / "report.html").read_text(encoding="utf-8")
    assert html.count("data:image/png;base64,") == 5


def test_compare_without_plots_starts_no_workers_and_imports_no_matplotlib(workdir, gains_file):
    cmd = ["compare", "configs/paper.yaml", *SHORT, "--gains", str(gains_file), "--no-plots"]
    mods, forks, _ = _probe([*cmd, "--out", "o"], workdir)
    assert forks == 0
    assert "matplotlib" not in mods
    assert "numba" in mods  # the compiled kernel ran


def test_export_and_init_import_neither_numba_nor_matplotlib(workdir, gains_file):
    mods, _, _ = _probe(["export", str(gains_file), "--format", "json", "--out", "e"], workdir)
    assert not {"numba", "matplotlib", "cvxpy"} & mods
    mods, _, _ = _probe(["init", "--out", "cfg.yaml"], workdir)
    assert not {"numba", "matplotlib", "cvxpy", "h5py"} & mods


_SAME_FILES = """
import sys
from pathlib import Path
import slipbench.api as api

out = Path(sys.argv[1])
with api.figure_pool() as pool:  # before any thread exists: forked workers
    assert pool.parallel
    res = api.compare(
        "configs/paper.yaml", sys.argv[2], runs=4, controllers=["canudas", "slip_compensated"]
    )
    pooled = res.plot(out / "pool", pool=pool)
serial = res.plot(out / "serial")
assert [p.name for p in pooled] == [p.name for p in serial]
for a, b in zip(pooled, serial):
    assert a.read_bytes() == b.read_bytes(), a.name
print(len(pooled))
"""


def test_figures_drawn_in_workers_are_the_files_drawn_here(workdir, gains_file):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    proc = run_child(
        [sys.executable, "-c", _SAME_FILES, str(workdir), str(gains_file)],
        cwd=workdir,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "5"


def _fails(path: Path) -> Path:
    msg = f"cannot draw {path.name}"
    raise OSError(msg)


def _writes(path: Path) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(b"x")
    return path


def test_a_pool_returns_paths_in_order_and_reraises_a_jobs_error(tmp_path):
    from slipbench.report.figures import FigurePool

    for processes in (1, 2):  # 2: workers if this process may fork, else here
        with FigurePool(processes) as pool:
            jobs = [(_writes, (tmp_path / f"{k}.png",)) for k in "abc"]
            assert pool.draw(jobs)() == [tmp_path / f"{k}.png" for k in "abc"]
        with FigurePool(processes) as pool, pytest.raises(OSError, match=r"cannot draw b\.png"):
            pool.draw([(_writes, (tmp_path / "a.png",)), (_fails, (tmp_path / "b.png",))])()


def _per_run_csv_by_the_writer(per_run) -> str:
    """What per_run.csv was: a csv.writer row of format_number cells per run."""
    import csv
    import io

    from slipbench.closedloop.metrics import METRICS
    from slipbench.closedloop.traces import format_number

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["controller", "run", *METRICS])
    for ctrl, table in per_run.items():
        for i in range(len(next(iter(table.values())))):
            w.writerow([ctrl, i, *(format_number(float(table[m][i])) for m in METRICS)])
    return buf.getvalue()


def test_per_run_csv_is_the_csv_writers_bytes():
    import numpy as np

    from slipbench.closedloop.metrics import METRICS
    from slipbench.report.tables import per_run_csv

    rng = np.random.default_rng(0)
    per_run = {}
    for ctrl in ("adaptive", 'odd, "name" %d'):
        table = {m: rng.standard_normal(50) * 10.0 ** rng.integers(-12, 12, 50) for m in METRICS}
        table["rms_e_x"][:4] = [np.nan, np.inf, -np.inf, -0.0]
        table["diverged_fraction"] = (rng.uniform(size=50) > 0.5).astype(float)
        table["iae_e_y"] = rng.integers(0, 5, 50)  # integers format as the writer did
        per_run[ctrl] = table
    assert per_run_csv(per_run) == _per_run_csv_by_the_writer(per_run)


def test_per_run_csv_in_pieces_is_the_same_file(tmp_path, monkeypatch):
    import numpy as np

    from slipbench.closedloop.metrics import METRICS
    from slipbench.io import write_text
    from slipbench.report import tables

    monkeypatch.setattr(tables, "PIECE_ROWS", 7)  # 50 runs: pieces of 7, 7, ..., 1
    rng = np.random.default_rng(1)
    per_run = {c: {m: rng.standard_normal(50) for m in METRICS} for c in ("a", "b")}
    pieces = list(tables.per_run_csv_pieces(per_run))
    assert len(pieces) == 1 + 2 * 8
    path = write_text(tmp_path / "per_run.csv", iter(pieces))
    assert path.read_bytes() == _per_run_csv_by_the_writer(per_run).encode()


@pytest.mark.parametrize("chunk", [None, 7])  # one chunk, and chunks of 7, 7, 6
def test_keep_and_no_bands_change_no_metric(workdir, paper_gains, monkeypatch, chunk):
    import numpy as np

    import slipbench
    import slipbench.experiments.compare as cmp
    from slipbench.errors import UsageError

    cfg = slipbench.load_config("configs/paper.yaml", {"trajectory.duration": 10.0})
    names = ["canudas", "ltv_unicycle", "adaptive"]
    whole = slipbench.compare(cfg, paper_gains, runs=20, controllers=names)
    if chunk is not None:
        monkeypatch.setattr(cmp, "CHUNK_RUNS", chunk)
    lean = slipbench.compare(cfg, paper_gains, runs=20, controllers=names, keep=2, bands=False)
    drawn = slipbench.compare(cfg, paper_gains, runs=20, controllers=names, keep=1)
    for res in (lean, drawn):
        for name in names:
            for m, v in whole.per_run[name].items():
                if m != "step_time_us":
                    np.testing.assert_array_equal(res.per_run[name][m], v, err_msg=m)
    assert lean.bands == {}
    assert {tr.runs for tr in lean.traces.values()} == {2}
    assert {tr.runs for tr in drawn.traces.values()} == {1}
    np.testing.assert_array_equal(
        lean.traces["adaptive"].e_true, whole.traces["adaptive"].e_true[:, :2]
    )
    if chunk is None:  # exact bands over every run, though one run's traces are kept
        for name in names:
            np.testing.assert_array_equal(
                drawn.bands[name].med["e_y"], whole.bands[name].med["e_y"]
            )
    with pytest.raises(UsageError, match="no bands"):
        lean.plot(workdir / "figs")
    with pytest.raises(UsageError, match="keep must be >= 1"):
        slipbench.compare(cfg, paper_gains, runs=2, controllers=names, keep=0)
