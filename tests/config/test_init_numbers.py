"""``slipbench init`` from a robot's own numbers: the derivation's rules hold for every robot,
the file says whether its design certified (and with which mu and rung), a design that does not
certify is written with the reason and exit 3, and bad numbers are one line, exit 2, nothing
written (marker ``bad_input``)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import yaml

import slipbench
import slipbench.api
from slipbench.cli import main
from slipbench.closedloop import trajectories
from slipbench.config.derive import RULES, check_numbers, derive_design
from slipbench.config.load import parse_config
from slipbench.config.presets import PRESETS, render_config
from slipbench.design.spec import DesignSpec, eta_bar
from slipbench.errors import SolverFailed, UsageError

from ..cli.test_reliability import _check

#: Robots well outside the zoo's grid too (tiny and slow, big and fast, fast loops, slow loops).
ROBOTS = [
    *itertools.product((0.1, 0.8), (0.2, 4.0), (0.005, 0.1), (0.0, 0.2, 0.5)),
    (0.05, 10.0, 0.001, 0.3),
    (2.0, 0.05, 0.5, 0.9),
    (0.43, 2.0, 0.02, 0.3),
]


@pytest.mark.parametrize(("b", "v", "T", "i"), ROBOTS)
def test_the_derived_design_keeps_every_rule(b, v, T, i):
    d = derive_design(b, v, T, i)
    cfg = parse_config(d.data, "derived")
    DesignSpec.from_config(cfg)  # not refused
    lo, hi = cfg.design.wheel_speed_ref
    assert cfg.design.slip == (0.0, i)
    assert 0 < lo < hi
    # eta_bar > 0 with at least the headroom's margin
    eta = eta_bar(v, hi, i)
    assert eta == pytest.approx(d.eta_bar)
    assert eta >= RULES.headroom * v - 1e-12
    # the design box turns at most turn_per_sample per sample and turn_rate per second
    alpha_max = (hi - lo * (1 - i)) / b
    assert T * alpha_max <= RULES.turn_per_sample + 1e-9
    assert alpha_max <= RULES.turn_rate + 1e-9
    # Psi inside the state box, e(0) inside Psi
    psi, emax = np.array(cfg.design.performance_box), np.array(cfg.design.error_max)
    assert np.all(psi < emax)
    assert np.all(np.abs(cfg.simulation.initial_error) <= psi)
    # Bryson's rule: Q e_max^2 = 1, R eta^2 = 1 (to the 3 digits written)
    np.testing.assert_allclose(np.diag(cfg.design.Q) * emax**2, 1.0, rtol=5e-3)
    np.testing.assert_allclose(cfg.design.R[0][0] * eta**2, 1.0, rtol=5e-3)
    # the trajectory's wheel speeds inside the reference range, with margin
    t = trajectories.time_grid(cfg.trajectory.duration, T)
    ref = trajectories.reference_wheels(cfg.trajectory, t, b, (lo, hi))
    assert ref.min() >= lo
    assert ref.max() <= hi
    assert cfg.trajectory.period / T >= RULES.min_samples - 1e-9


def test_the_derivation_is_pure_and_the_numbers_are_rounded():
    a = derive_design(0.43, 2.0, 0.02, 0.3, name="x")
    b = derive_design(0.43, 2.0, 0.02, 0.3, name="x")
    assert a == b
    for value in (*a.data["design"]["wheel_speed_ref"], *a.data["design"]["error_max"]):
        assert float(f"{value:.3g}") == value


def _fake_solve(mu=12.5, attempts=("delta form, clarabel defaults: optimal_inaccurate",)):
    class Gains:
        pass

    g = Gains()
    g.mu = mu
    g.attempts = (*attempts, "delta form, clarabel equilibrate_max_iter=50: optimal")
    return lambda config: g


def test_the_header_says_certified_with_mu_and_rung_and_the_text_parses(monkeypatch):
    monkeypatch.setattr(slipbench.api, "synthesize", _fake_solve())
    res = slipbench.init_config(wheel_base=0.3, max_wheel_speed=1.0, sample_time=0.05)
    assert res.certified is True
    assert res.mu == 12.5
    assert res.rung == 2
    assert res.attempt == "delta form, clarabel equilibrate_max_iter=50"
    assert str(res) == res.text
    head = " ".join(line[2:] for line in res.text.splitlines() if line.startswith("#"))
    assert "Certified when written: mu = 12.5 (the certificate passed), with rung 2" in head
    assert "equilibrate_max_iter=50" in head
    assert "wheel base 0.3 m, max wheel speed 1 m/s, sample time 0.05 s, largest slip 0.2" in head
    cfg = parse_config(yaml.safe_load(res.text), "init")
    assert cfg.name == "my_robot"
    assert cfg.robot.wheel_base == 0.3
    for line in res.text.splitlines():
        if line.strip() and not line.lstrip().startswith("#") and not line.endswith(":"):
            assert "#" in line, line  # every value says what it is, as in the presets


def test_a_design_that_does_not_certify_is_written_with_the_reason_and_exit_3(
    workdir, capsys, monkeypatch
):
    def fails(config):
        msg = "solver clarabel returned status 'optimal_inaccurate' (tried a; b)"
        raise SolverFailed(msg, "optimal_inaccurate", ("a", "b"))

    monkeypatch.setattr(slipbench.api, "synthesize", fails)
    argv = ["init", "--out", "mine.yaml", "--wheel-base", "0.3", "--max-wheel-speed", "1"]
    assert main([*argv, "--sample-time", "0.05", "--name", "mine"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "did not certify" in err
    assert "slipbench synth mine.yaml" in err
    text = (workdir / "mine.yaml").read_text()
    head = " ".join(line[2:] for line in text.splitlines() if line.startswith("#"))
    assert "Did not certify when written: solver clarabel returned status" in head
    assert "(tried" not in head
    assert parse_config(yaml.safe_load(text), "x").name == "mine"


def test_presets_are_unchanged_and_not_solved(monkeypatch):
    monkeypatch.setattr(slipbench.api, "synthesize", None)  # a solve would fail
    for name in PRESETS:
        res = slipbench.init_config(name)
        assert res.text == render_config(name)
        assert res.certified is None
    assert slipbench.init_config().text == render_config("paper")


def _init(workdir, capsys, *numbers: str, code: int = 0):
    rc = main(["init", "--out", "mine.yaml", *numbers])
    out, err = capsys.readouterr()
    assert rc == code, err
    return out, (workdir / "mine.yaml").read_text()


@pytest.mark.slow
@pytest.mark.parametrize(
    "numbers",
    [
        # the issue's datasheet robot (refused from the paper config: eta_bar < 0)
        ("--wheel-base", "0.43", "--max-wheel-speed", "2.0", "--sample-time", "0.02",
         "--max-slip", "0.3"),
        # the issue's small robot (no one-key change of the paper config helps)
        ("--wheel-base", "0.235", "--max-wheel-speed", "0.306", "--sample-time", "0.05"),
    ],
    ids=["datasheet-robot", "small-robot"],
)  # fmt: skip
def test_the_issues_robots_certify_through_init_and_then_through_synth(workdir, capsys, numbers):
    out, text = _init(workdir, capsys, *numbers)
    assert "certified, mu = " in out
    assert "# Certified when written: mu = " in text
    assert main(["synth", "mine.yaml", "--no-advice"]) == 0
    assert "certificate: PASSED" in capsys.readouterr().out


# the ranges of init's numbers (issue 36), as the error lines and --help state them
B_RANGE = "--wheel-base: expected a number in [0.001, 100] [m]"
V_RANGE = "--max-wheel-speed: expected a number in [0.001, 100] [m/s]"
T_RANGE = "--sample-time: expected a number in [0.0001, 0.5] [s]"
I_RANGE = "--max-slip: expected a slip in [0, 0.99]"
BAD = [
    ("b-zero", ["--wheel-base", "0"], B_RANGE + ", found 0"),
    ("b-negative", ["--wheel-base", "-0.3"], B_RANGE),
    ("b-nan", ["--wheel-base", "nan"], "--wheel-base: expected a finite number"),
    ("b-inf", ["--wheel-base", "inf"], "--wheel-base: expected a finite number"),
    ("b-overflow", ["--wheel-base", "1e999"], "--wheel-base: expected a finite number"),
    ("b-text", ["--wheel-base", "wide"], "--wheel-base"),
    ("v-zero", ["--max-wheel-speed", "0"], V_RANGE),
    ("v-negative", ["--max-wheel-speed", "-1"], V_RANGE),
    ("v-nan", ["--max-wheel-speed", "nan"], "--max-wheel-speed: expected a finite number"),
    ("v-minus-inf", ["--max-wheel-speed", "-inf"], "--max-wheel-speed: expected a finite"),
    ("T-zero", ["--sample-time", "0"], T_RANGE + ", found 0"),
    ("T-negative", ["--sample-time", "-0.01"], T_RANGE),
    ("T-nan", ["--sample-time", "nan"], "--sample-time: expected a finite number"),
    ("T-inf", ["--sample-time", "inf"], "--sample-time: expected a finite number"),
    ("T-longer-than-the-trajectory", ["--sample-time", "30"], "too long for the trajectory"),
    ("T-too-few-samples", ["--sample-time", "0.6"], "needs T_m <= 0.5 s"),
    ("slip-negative", ["--max-slip", "-0.1"], I_RANGE + ", found -0.1"),
    ("slip-one", ["--max-slip", "1"], I_RANGE + ", found 1"),
    ("slip-above-one", ["--max-slip", "1.5"], I_RANGE),
    # issue 36: beyond the design's bounds (10^6) or below a physical floor, never an overflow
    ("b-huge", ["--wheel-base", "1e308"], B_RANGE + ", found 1e+308"),
    ("b-tiny", ["--wheel-base", "1e-308"], B_RANGE + ", found 1e-308"),
    (
        "b-above-design-bound",
        ["--wheel-base", "2e6"],
        B_RANGE,
    ),
    ("b-below-1mm", ["--wheel-base", "0.0009"], B_RANGE),
    ("v-huge", ["--max-wheel-speed", "1e308"], V_RANGE + ", found 1e+308"),
    ("v-tiny", ["--max-wheel-speed", "1e-308"], V_RANGE + ", found 1e-308"),
    (
        "v-above-100",
        ["--max-wheel-speed", "101"],
        V_RANGE,
    ),
    ("T-tiny", ["--sample-time", "1e-308"], T_RANGE + ", found 1e-308"),
    ("T-below-0.1ms", ["--sample-time", "9e-5"], T_RANGE),
    ("T-huge", ["--sample-time", "1e308"], "needs T_m <= 0.5 s"),
    ("slip-near-one", ["--max-slip", "0.999999"], I_RANGE + ", found 0.999999"),
    ("slip-nan", ["--max-slip", "nan"], "--max-slip: expected a finite number"),
    ("name-bad", ["--name", "my robot"], "--name: expected letters, digits"),
    ("name-empty", ["--name", ""], "--name: expected letters, digits"),
    ("with-robot", ["--robot", "jackal"], "--robot is for a preset and --wheel-base"),
    ("with-paper-robot", ["--robot", "paper"], "--robot is for a preset"),
    ("with-from-trajectory", ["--from-trajectory"], "--from-trajectory is for a preset"),
]
GOOD = {"--wheel-base": "0.3", "--max-wheel-speed": "1.0", "--sample-time": "0.02"}


def _argv(change: list[str]) -> list[str]:
    numbers = dict(GOOD)
    extra = []
    for flag, value in zip(change[::2], change[1::2], strict=False):
        if flag in numbers:
            numbers[flag] = value
        else:
            extra += [flag, value]
    if len(change) % 2:
        extra.append(change[-1])
    return ["init", "--out", "mine.yaml", *itertools.chain(*numbers.items()), *extra]


@pytest.mark.bad_input
@pytest.mark.parametrize(("change", "needle"), [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_bad_numbers_are_one_line_exit_2_and_nothing_written(workdir, capsys, change, needle):
    _check(workdir, capsys, _argv(change), 2, needle)


@pytest.mark.bad_input
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--wheel-base", "0.3"], "missing --max-wheel-speed, --sample-time"),
        (["--max-slip", "0.1"], "missing --wheel-base, --max-wheel-speed, --sample-time"),
        (["--name", "mine", "--sample-time", "0.01"], "missing --wheel-base, --max-wheel-speed"),
    ],
    ids=["only-b", "only-slip", "name-and-T"],
)
def test_incomplete_numbers_are_one_line_exit_2(workdir, capsys, argv, needle):
    _check(workdir, capsys, ["init", "--out", "mine.yaml", *argv], 2, needle)


@pytest.mark.bad_input
def test_an_existing_file_is_not_overwritten_and_nothing_is_solved(workdir, capsys, monkeypatch):
    monkeypatch.setattr(slipbench.api, "synthesize", None)  # a solve would fail
    (workdir / "mine.yaml").write_text("mine\n")
    _check(workdir, capsys, _argv([]), 2, "mine.yaml: exists already")
    (workdir / "adir").mkdir()
    argv = [a if a != "mine.yaml" else "adir" for a in _argv([])]
    _check(workdir, capsys, [*argv, "--force"], 2, "adir: is a directory")


@pytest.mark.bad_input
@pytest.mark.parametrize(
    "kwargs",
    [
        {"wheel_base": 0.0},
        {"max_wheel_speed": float("nan")},
        {"sample_time": -1.0},
        {"max_slip": 1.0},
        {"sample_time": 25.0},
        {"name": "a/b"},
        {"wheel_base": 1e308},
        {"wheel_base": 1e-308},
        {"max_wheel_speed": 1e308},
        {"sample_time": 1e-308},
        {"max_slip": 0.999999},
    ],
)
def test_the_api_refuses_the_same_numbers(kwargs, monkeypatch):
    monkeypatch.setattr(slipbench.api, "synthesize", None)
    numbers = {"wheel_base": 0.3, "max_wheel_speed": 1.0, "sample_time": 0.02, **kwargs}
    with pytest.raises(UsageError):
        slipbench.init_config(**numbers)
    with pytest.raises(UsageError):
        check_numbers({"max_slip": 0.2, "name": "ok", **numbers})
    with pytest.raises(UsageError, match="one or the other"):
        slipbench.init_config("jackal", wheel_base=0.3)


def test_the_ranges_are_inside_the_designs_bounds_and_said_in_the_help(capsys):
    from slipbench.config.derive import NUMBER_BOUNDS
    from slipbench.design.spec import MAX_MAGNITUDE

    for option, (lo, hi, _) in NUMBER_BOUNDS.items():
        assert 0 <= lo < hi <= MAX_MAGNITUDE, option
    assert NUMBER_BOUNDS["--sample-time"][1] == RULES.period / RULES.min_samples
    assert NUMBER_BOUNDS["--max-slip"][1] < 1
    assert main(["init", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for option, (lo, hi, _) in NUMBER_BOUNDS.items():
        assert f"in [{lo:g}, {hi:g}]" in text, option


CORNERS = list(itertools.product((1e-3, 100), (1e-3, 100), (1e-4, 0.5), (0.0, 0.99)))


@pytest.mark.parametrize(("b", "v", "T", "i"), CORNERS)
def test_every_corner_of_the_ranges_derives_a_design_the_spec_accepts(b, v, T, i):
    # in range, the derived design is never refused for its numbers (only a solve decides)
    DesignSpec.from_config(parse_config(derive_design(b, v, T, i).data, "corner"))
