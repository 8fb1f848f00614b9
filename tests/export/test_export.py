"""The exported law: C compiles warning-free and matches the Python law (double and float,
under sanitizers too), JSON round-trips, ROS 2 parameters carry every number."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from dataclasses import replace

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

import slipbench
from slipbench.cli import main
from slipbench.errors import (
    DesignInfeasible,
    DesignRefused,
    DesignUncertified,
    SlipbenchError,
    SolverFailed,
    UsageError,
)
from slipbench.export import LawData, check_options, export_law, load_law, write_json

from ..conftest import PAPER_YAML, run_child

CC = shutil.which("cc")


def _make(directory, *targets) -> str:
    assert CC, "no C compiler (cc) on PATH: the C export cannot be checked (install gcc)"
    proc = subprocess.run(
        ["make", "-s", "-C", str(directory), *targets], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "warning" not in proc.stderr.lower(), proc.stderr
    return proc.stdout


@pytest.fixture(scope="module")
def paper_law_data(paper_gains):
    return LawData.from_gains(paper_gains)


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["double", "float"])
def test_the_c_export_compiles_strictly_and_matches_the_python_law(
    tmp_path, paper_law_data, precision
):
    files = export_law(paper_law_data, tmp_path, "c", precision=precision)
    assert {p.name for p in files} == {
        "slipbench_law.h",
        "slipbench_law.c",
        "slipbench_test_vectors.h",
        "slipbench_test.c",
        "Makefile",
        "CMakeLists.txt",
    }
    out = _make(tmp_path, "test")
    assert f"1200 vectors ({precision})" in out
    assert "flag mismatches 0" in out
    out = _make(tmp_path, "sanitize")  # ASan + UBSan, aborting on the first finding
    assert "flag mismatches 0" in out


#: The largest frame a function of the exported test program may need under the sanitizers
#: [bytes] (measured: ~600), and the stack it must run in (every table is static const).
MAX_FRAME, SMALL_STACK = 4096, 64 * 2**10


def test_the_test_program_needs_a_small_stack_and_no_heap(tmp_path, paper_law_data):
    """Issue 36, the exported C under ASan: every design exports 16 vertex gains and at most
    1200 test vectors (the paper's, the most: a design only loses vectors near its boundaries),
    all in static const tables, so no design's arrays are on the stack or the heap."""
    import resource

    assert CC, "no C compiler (cc) on PATH"
    export_law(paper_law_data, tmp_path, "c")
    vectors = (tmp_path / "slipbench_test_vectors.h").read_text()
    assert "#define SLIPBENCH_N_VECTORS 1200" in vectors
    arrays = [line for line in vectors.splitlines() if "[" in line and "=" in line]
    assert len(arrays) == 5
    assert all(line.startswith("static const ") for line in arrays)
    program = (tmp_path / "slipbench_test.c").read_text()
    for word in ("malloc", "calloc", "realloc", "alloca", "free("):
        assert word not in program
    flags = ["-std=c99", "-O1", "-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined"]
    for name in ("slipbench_law.c", "slipbench_test.c"):
        cmd = [CC, *flags, "-fstack-usage", "-c", name]
        subprocess.run(cmd, cwd=tmp_path, check=True, timeout=120)
    frames = [
        line.split("\t")
        for su in tmp_path.glob("*.su")
        for line in su.read_text().splitlines()
        if line
    ]
    assert frames
    assert all(kind == "static" for _, _, kind in frames), frames  # no VLA, no alloca
    assert max(int(size) for _, size, _ in frames) <= MAX_FRAME, frames

    def small_stack() -> None:  # pragma: no cover - runs in the child
        resource.setrlimit(resource.RLIMIT_STACK, (SMALL_STACK, SMALL_STACK))

    _make(tmp_path, "slipbench_test_san")
    proc = run_child(
        ["./slipbench_test_san"],
        cwd=tmp_path,
        timeout=120,
        preexec_fn=small_stack,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "flag mismatches 0" in proc.stdout


def test_make_sanitize_under_a_virtual_memory_limit_says_why_in_one_line(tmp_path, paper_law_data):
    """Issue 36: ASan "failed to allocate" its shadow memory (design-independent) under a
    limit on virtual memory; the Makefile says so in one line instead."""
    import resource

    export_law(paper_law_data, tmp_path, "c")
    _make(tmp_path, "slipbench_test_san")
    limit = 3 * 2**30

    def limited() -> None:  # pragma: no cover - runs in the child
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    proc = run_child(
        ["make", "-s", "-C", str(tmp_path), "sanitize"],
        timeout=120,
        preexec_fn=limited,
    )
    assert proc.returncode != 0
    # make's own "*** Error" line says "make:" or, under another make (`make test`), "make[1]:"
    lines = [line for line in proc.stderr.splitlines() if not re.match(r"make(\[\d+\])?: ", line)]
    assert lines == [
        "make sanitize: AddressSanitizer needs unlimited virtual memory for its shadow memory, "
        f"but ulimit -v is {limit // 1024} KiB (run: ulimit -v unlimited; make sanitize)"
    ], proc.stderr
    assert "ReserveShadowMemoryRange" not in proc.stderr + proc.stdout


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["double", "float"])
def test_the_test_program_passes_for_a_robot_1_mm_wide(tmp_path, precision):
    """Issue 36: the smallest wheel base init accepts gives gains of ~2500; the float build is
    accurate relative to them (|dK| 3.7e-4, 1.5e-7 relative) and failed an absolute 1e-4."""
    res = slipbench.init_config(wheel_base=1e-3, max_wheel_speed=1.0, sample_time=0.02)
    assert res.certified, res.reason
    data = LawData.from_gains(res.gains)
    assert np.abs(data.gains).max() > 1e3
    export_law(data, tmp_path, "c", precision=precision)
    for target in ("test", "sanitize"):
        out = _make(tmp_path, target)
        assert f"({precision})" in out
        assert "flag mismatches 0" in out


def test_the_c_source_allocates_nothing_and_keeps_no_mutable_state(tmp_path, paper_law_data):
    export_law(paper_law_data, tmp_path, "c", prefix="robot1")
    source = (tmp_path / "robot1_law.c").read_text()
    header = (tmp_path / "robot1_law.h").read_text()
    for word in ("malloc", "calloc", "free(", "stdlib"):
        assert word not in source
    assert "#include <math.h>" in source
    tables = [line for line in source.splitlines() if line.startswith("static ")]
    assert all(
        line.startswith(("static const", "static int", "static void", "static R"))
        for line in tables
    )
    assert "typedef double robot1_real;" in header
    assert "int robot1_wheels(const robot1_real e[3]" in header
    assert "int robot1_gain(const robot1_real gamma[4], robot1_real K[6]);" in header
    p = paper_law_data.provenance
    for text in (p["config_sha256"], p["data_sha256"], "mu = 147.674", "clarabel"):
        assert text in header
    assert "#define ROBOT1_SAMPLE_TIME 0.1" in header


def test_json_round_trips_to_the_same_law(tmp_path, paper_gains, paper_law_data):
    (path,) = export_law(paper_law_data, tmp_path, "json")
    body = json.loads(path.read_text())
    assert body["schema"] == "slipbench.law/1"
    assert np.asarray(body["gains"]).shape == (16, 2, 3)
    assert np.asarray(body["vertices"]).shape == (16, 4)
    law = slipbench.load_law(path)
    rng = np.random.default_rng(1)
    e = rng.normal(0, 0.2, (500, 3))
    v = rng.uniform(0.2, 1.8, (500, 2))
    s = rng.uniform(0.0, 0.5, (500, 2))
    a, fa = law.with_flags(e, v, s)
    b, fb = paper_gains.law().with_flags(e, v, s)
    assert_allclose(a, b, rtol=0, atol=0)
    assert (fa == fb).all()


def test_write_json_sits_beside_load_law(tmp_path, paper_gains, paper_law_data):
    (path,) = write_json(paper_law_data, tmp_path, prefix="robot1")
    assert path.name == "robot1.json"
    assert_allclose(load_law(path).gains, paper_gains.gains, rtol=0, atol=0)


@pytest.mark.bad_input
@pytest.mark.parametrize("fmt", ["c", "ros2", "json"])
@pytest.mark.parametrize(
    ("options", "needle"),
    [
        ({"prefix": "1law"}, "--prefix '1law': expected a C identifier"),
        ({"prefix": "int"}, "not a C keyword"),
        ({"precision": "half"}, "--precision 'half': expected one of double, float"),
    ],
)
def test_every_format_checks_the_options_the_same_way(
    tmp_path, paper_law_data, fmt, options, needle
):
    kw = {"prefix": "slipbench", "precision": "double", **options}
    with pytest.raises(UsageError, match=needle):
        check_options(fmt, **kw)
    with pytest.raises(UsageError, match=needle):
        export_law(paper_law_data, tmp_path, fmt, **kw)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.bad_input
def test_an_unknown_format_is_refused(tmp_path, paper_law_data):
    with pytest.raises(UsageError, match="--format 'rust': expected one of c, ros2, json"):
        export_law(paper_law_data, tmp_path, "rust")
    assert list(tmp_path.iterdir()) == []


def test_load_law_refuses_another_schema(tmp_path):
    p = tmp_path / "x.json"
    p.write_text(json.dumps({"schema": "other/1"}))
    with pytest.raises(SlipbenchError, match="schema 'other/1'"):
        load_law(p)


def test_ros2_parameters_carry_every_number(tmp_path, paper_law_data):
    (path,) = export_law(paper_law_data, tmp_path, "ros2", node="tracker")
    params = yaml.safe_load(path.read_text())["tracker"]["ros__parameters"]
    assert len(params["vertices"]) == 64
    assert len(params["gains"]) == 96
    assert_allclose(np.reshape(params["gains"], (16, 2, 3)), paper_law_data.gains, rtol=0, atol=0)
    assert params["wheel_speed_ref_bounds"] == [0.4, 1.5]
    assert params["slip_bounds"] == [0.1, 0.3]
    assert params["config_sha256"] == paper_law_data.provenance["config_sha256"]


@pytest.fixture(scope="module")
def analysed_law_data(paper_analysed):
    return LawData.from_gains(paper_analysed)


def test_every_export_carries_the_slip_error_figures(tmp_path, paper_analysed, analysed_law_data):
    s = paper_analysed.slip
    prov = analysed_law_data.provenance["slip_error"]
    assert prov["slip_error_tolerated"] == s.tolerated
    assert prov["ultimate_level"] == s.analysis.ultimate_level
    figures = f"delta* = {s.tolerated:.4g} (refuted at {s.refuted:.4g})"
    c_dir, ros_dir, json_dir = (tmp_path / d for d in ("c", "ros2", "json"))
    export_law(analysed_law_data, c_dir, "c")
    header = " ".join(
        line.lstrip(" *") for line in (c_dir / "slipbench_law.h").read_text().splitlines()
    )
    for text in (figures, f"r^2 = {s.analysis.ultimate_level:.4g}", "LPV model (14)"):
        assert text in header, text
    (ros,) = export_law(analysed_law_data, ros_dir, "ros2", node="tracker")
    text = ros.read_text()
    params = yaml.safe_load(text)["tracker"]["ros__parameters"]
    assert params["slip_error_tolerated"] == s.tolerated
    assert figures in " ".join(line.lstrip("# ") for line in text.splitlines())
    (js,) = export_law(analysed_law_data, json_dir, "json")
    body = json.loads(js.read_text())["provenance"]["slip_error"]
    assert body == {**s.to_json(), "summary": s.line(), "scope": slipbench.api.SLIP_ERROR_SCOPE}


def test_an_export_without_the_figures_says_they_are_not_stored(tmp_path, paper_law_data):
    assert paper_law_data.provenance["slip_error"] is None
    (ros,) = export_law(paper_law_data, tmp_path / "r", "ros2")
    assert "slip_error_tolerated:" not in ros.read_text()
    assert "not stored in the artefact" in ros.read_text()
    export_law(paper_law_data, tmp_path / "c", "c")
    assert "not stored in the artefact" in (tmp_path / "c" / "slipbench_law.h").read_text()


def test_the_json_export_stays_strict_json_with_non_finite_figures(tmp_path, paper_analysed):
    s = paper_analysed.slip
    unrefuted = replace(paper_analysed, slip=replace(s, refuted=float("inf")))
    (js,) = export_law(LawData.from_gains(unrefuted), tmp_path, "json")
    body = json.loads(js.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert body["provenance"]["slip_error"]["slip_error_refuted"] is None


@pytest.mark.slow
def test_export_over_the_cli_then_make_test(workdir, capsys):
    assert main(["export", "configs/paper.yaml", "--format", "c", "--out", "out/c"]) == 0
    assert "check it: make -C out/c test" in capsys.readouterr().out
    assert "flag mismatches 0" in _make(workdir / "out" / "c", "test")
    assert main(["export", "artifacts/paper.h5", "--format", "json", "--out", "out/j"]) == 0
    assert (workdir / "out" / "j" / "slipbench.json").exists()


designs = st.fixed_dictionaries(
    {
        "r": st.floats(1.0, 30.0),
        "slip_hi": st.floats(0.2, 0.3),
        "psi": st.floats(0.5, 1.0),
    }
)


#: Drawn designs that certify and are exported and checked (hypothesis draws until it has as
#: many, discarding the others with ``assume``; the test asserts that it got them all).
CERTIFIED_DRAWS = 3
#: What a drawn design may legitimately fail with; any other error fails the test.
DESIGN_FAILURES = (DesignRefused, DesignInfeasible, SolverFailed, DesignUncertified)


@pytest.mark.slow
def test_the_c_law_equals_the_python_law_for_random_certified_designs(tmp_path_factory):
    checked = []

    @settings(
        max_examples=CERTIFIED_DRAWS,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.filter_too_much],
    )
    @given(d=designs)
    def check(d):
        cfg = slipbench.load_config(
            PAPER_YAML,
            {
                "design.R": [d["r"], d["r"]],
                "design.slip.1": d["slip_hi"],
                "design.performance_box": [0.3 * d["psi"], 0.3 * d["psi"], 0.17 * d["psi"]],
            },
        )
        try:
            gains = slipbench.synthesize(cfg)
        except DESIGN_FAILURES:
            gains = None
        assume(gains is not None)  # not every drawn design certifies; those are not exported
        out = tmp_path_factory.mktemp("law")
        export_law(LawData.from_gains(gains), out, "c")
        assert "flag mismatches 0" in _make(out, "test")
        checked.append(d)

    check()
    assert len(checked) >= CERTIFIED_DRAWS, f"only {len(checked)} drawn designs were checked"
