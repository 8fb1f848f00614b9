"""The exported estimator: its C compiles warning-free and equals the numpy estimator on the
test vectors (double to 1e-12, float to its stated tolerance, every flag), refuses a
non-finite input, allocates nothing; and the vectors visit every case the estimators tell
apart."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest

from slipbench.closedloop import sensors as sn
from slipbench.closedloop.estimators.ekf import EkfParams
from slipbench.closedloop.estimators.interval import IntervalParams
from slipbench.export import LawData, export_law
from slipbench.export.estimator_c import FLOAT_TOLERANCE
from slipbench.export.estimator_vectors import (
    FLAG_INCONSISTENT,
    FLAG_UNOBSERVABLE,
    PHASES,
    make_estimator_vectors,
)
from slipbench.export.estimatordata import EstimatorData

from ..conftest import run_child

CC = shutil.which("cc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc) on PATH")

B, T, RHO, Q = 0.5, 0.1, 0.5, 0.05  # the paper's b [m] and T_m [s]; rho [1/s], q [1/sqrt(s)]

#: Two sensor sets: the config's defaults with noise bounds (the interval needs them), and a
#: hard one: coarse encoders, a biased gyro slower than the control loop (stale samples), a
#: speed source at 5 Hz, two samples late, losing 30 % of its values.
SENSORS = {
    "default": sn.Sensors(
        sn.Encoders(2048, 0.1), sn.Gyro(100.0, 0.002, 0.006), sn.SpeedSource(10.0, 0, 0.02, 0.05), T
    ),
    "late": sn.Sensors(
        sn.Encoders(512, 0.1),
        sn.Gyro(4.0, 0.004, 0.012, 0.003),
        sn.SpeedSource(5.0, 2, 0.03, 0.09, 0.3),
        T,
    ),
}


def estimator(name: str, sensors: str) -> EstimatorData:
    s = SENSORS[sensors]
    if name == "ekf":
        return EstimatorData(EkfParams.from_sensors(s, B, slip_rate_std=Q), s)
    return EstimatorData(IntervalParams.from_sensors(s, B, slip_rate=RHO), s)


@pytest.fixture(scope="module")
def law(paper_gains):
    return LawData.from_gains(paper_gains)


def _build(directory, *targets) -> None:
    proc = subprocess.run(
        ["make", "-s", "-C", str(directory), *targets], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "warning" not in proc.stderr.lower(), proc.stderr


def _run(directory, program="./slipbench_estimator_test"):
    return run_child([program], cwd=directory, timeout=120)


_LINE = re.compile(
    r"(\d+) estimator vectors \((\w+), (\w+)\): max \|d estimate\| = (\S+), "
    r"max \|d half-width\| = (\S+) \(relative to 1 \+ \|value\|\), flag mismatches (\d+), "
    r"non-finite input refused: (\w+), tolerance (\S+)"
)


@needs_cc
@pytest.mark.parametrize("precision", ["double", pytest.param("float", marks=pytest.mark.slow)])
@pytest.mark.parametrize("sensors", ["default", "late"])
@pytest.mark.parametrize("name", ["ekf", "interval"])
def test_the_exported_c_equals_the_numpy_estimator(tmp_path, law, name, sensors, precision):
    """Issue 33, item 6: 400 samples of sensors.sense over a run with standstill, slip
    changes, a stretch without speed source, a pivot and dropouts.  Measured: double 1.6e-16
    (ekf) and 0 (interval), float 1.5e-7, no flag mismatch."""
    files = export_law(law, tmp_path, "c", precision=precision, estimator=estimator(name, sensors))
    assert {p.name for p in files} >= {
        "slipbench_estimator.h",
        "slipbench_estimator.c",
        "slipbench_estimator_test_vectors.h",
        "slipbench_estimator_test.c",
    }
    _build(tmp_path, "slipbench_estimator_test")
    proc = _run(tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    m = _LINE.fullmatch(proc.stdout.strip())
    assert m, proc.stdout
    n, got_name, got_precision, d_est, d_half, mismatches, refused, tol = m.groups()
    assert (int(n), got_name, got_precision) == (400, name, precision)
    limit = 1e-12 if precision == "double" else FLOAT_TOLERANCE
    assert float(tol) == limit
    assert float(d_est) <= limit
    assert float(d_half) <= limit
    assert (int(mismatches), refused) == (0, "yes")


def _vectors_text(directory):
    return (directory / "slipbench_estimator_test_vectors.h").read_text()


@needs_cc
def test_the_test_program_fails_on_a_wrong_vector(tmp_path, law):
    """It can fail: an expected estimate off by 1e-9, or one flag flipped, is reported."""
    export_law(law, tmp_path, "c", estimator=estimator("interval", "late"))
    original = _vectors_text(tmp_path)
    head, rows = original.split("SLIPBENCH_ETV_ESTIMATE[400][2] = {\n", 1)
    first, rest = rows.split("\n", 1)
    a, b = (float(x) for x in first.strip(" {},").split(", "))
    row = "    {" + repr(a + 1e-9 * (1 + abs(a))) + ", " + repr(b) + "},"
    (tmp_path / "slipbench_estimator_test_vectors.h").write_text(
        head + "SLIPBENCH_ETV_ESTIMATE[400][2] = {\n" + row + "\n" + rest
    )
    _build(tmp_path, "slipbench_estimator_test")
    proc = _run(tmp_path)
    assert proc.returncode == 1, proc.stdout
    assert "max |d estimate| = 1e-09" in proc.stdout, proc.stdout

    flags = re.search(r"SLIPBENCH_ETV_FLAGS\[400\] = \{(\d+)", original)
    flipped = original[: flags.start(1)] + str(int(flags.group(1)) ^ 1) + original[flags.end(1) :]
    (tmp_path / "slipbench_estimator_test_vectors.h").write_text(flipped)
    _build(tmp_path, "slipbench_estimator_test")
    proc = _run(tmp_path)
    assert proc.returncode == 1, proc.stdout
    assert "vector 0: flags" in proc.stdout
    assert "flag mismatches 1," in proc.stdout


@pytest.mark.parametrize("name", ["ekf", "interval"])
def test_the_c_allocates_nothing_and_keeps_no_mutable_state(tmp_path, law, name):
    export_law(law, tmp_path, "c", prefix="robot1", estimator=estimator(name, "late"))
    source = (tmp_path / "robot1_estimator.c").read_text()
    header = (tmp_path / "robot1_estimator.h").read_text()
    code = source + header
    for word in ("malloc", "calloc", "realloc", "alloca", "free(", "stdlib", "stdio"):
        assert word not in code, word
    includes = re.findall(r"#include (\S+)", source) + re.findall(r"#include (\S+)", header)
    assert sorted(includes) == ['"robot1_estimator.h"', '"robot1_law.h"', "<math.h>"]
    statics = [line for line in source.splitlines() if line.startswith("static ")]
    assert statics
    assert all(re.match(r"static (const R \w+ = |(int|void|R) \w+\()", s) for s in statics)
    assert "int robot1_estimator_step(robot1_estimator_state *state," in header
    assert "void robot1_estimator_init(robot1_estimator_state *state);" in header
    assert "#define ROBOT1_ESTIMATOR_SLOTS 3" in header  # L + 1: the ring is fixed in size
    assert f'#define ROBOT1_ESTIMATOR_NAME "{name}"' in header
    assert "nothing of it runs on a robot" in header  # the oracle


@needs_cc
@pytest.mark.slow
def test_the_estimator_is_clean_under_the_sanitizers_and_builds_with_cmake(tmp_path, law):
    c_dir = tmp_path / "c"
    export_law(law, c_dir, "c", prefix="robot1", estimator=estimator("interval", "late"))
    _build(c_dir, "sanitize")  # ASan + UBSan, aborting on the first finding, both programs
    build = tmp_path / "build"
    for argv in (
        ["cmake", "-S", str(c_dir), "-B", str(build)],
        ["cmake", "--build", str(build)],
        ["ctest", "--test-dir", str(build), "--output-on-failure"],
    ):
        if shutil.which(argv[0]) is None:
            pytest.skip(f"no {argv[0]} on PATH")
        proc = run_child(argv, timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "robot1_estimator_vectors" in proc.stdout
    assert "100% tests passed" in proc.stdout


def test_the_vectors_visit_every_case(law):
    """Standstill and the straight stretch without speed source are unobservable (the interval
    says so), the speed source drops values and is out in the tunnel, the slow gyro is stale
    in some samples; and under the sensors' bounds the interval holds the true slip."""
    est = estimator("interval", "late")
    v = make_estimator_vectors(est, law.v_ref_bounds, law.slip_bounds)
    ends = np.cumsum([n for _, n in PHASES])
    phase = {name: slice(end - n, end) for (name, n), end in zip(PHASES, ends, strict=True)}
    assert len(v.flags) == ends[-1] == 400
    late = est.params.latency  # the tunnel's first L samples still get the speeds before it
    tunnel = slice(
        phase["straight, no speed source"].start + late, phase["pivot on the left wheel"].start
    )
    unobservable = (v.flags & FLAG_UNOBSERVABLE) > 0
    assert unobservable[phase["standstill"]].all()
    assert unobservable[tunnel].all()
    assert unobservable[phase["pivot on the left wheel"]].all()
    assert not unobservable[phase["curves again"]].all()
    assert not (v.flags & FLAG_INCONSISTENT).any()
    gyro_samples, speed_valid, speed_samples = v.counts.T
    assert (speed_valid[tunnel] == 0).all()
    lost = (speed_samples > 0) & (speed_valid == 0)
    assert lost[phase["curves"]].any()
    assert lost[phase["curves again"]].any()
    assert (gyro_samples == 0).any()  # the 4 Hz gyro is stale in some samples
    assert (gyro_samples > 0).any()
    assert (v.inputs[phase["standstill"], :2] == 0).all()
    assert (v.inputs[phase["pivot on the left wheel"], 1] == 0).all()
    lo, hi = v.estimate - v.half_width, v.estimate + v.half_width
    assert ((lo <= v.slip) & (v.slip <= hi)).all()
    # on the default sensors the tunnel widens the bound, the speed source's return shrinks it
    v = make_estimator_vectors(estimator("interval", "default"), law.v_ref_bounds, law.slip_bounds)
    straight = v.half_width[phase["straight, no speed source"]].max(axis=1)
    assert straight[-1] > 10 * np.median(v.half_width[phase["slip change"]])
    assert np.median(v.half_width[phase["curves again"]]) < 0.1 * straight[-1]
