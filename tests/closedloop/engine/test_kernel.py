"""The compiled kernel against the numpy reference loop: every trace sample and streamed sum
within 1e-12 relative (to the larger of the value and the largest magnitude of its trace or
sum column), and the same integers (clip counts, divergence samples).

The engines are not bit-identical: the kernel computes sin and cos with its own vectorised
polynomials (within 1 ulp of libm, :mod:`slipbench.closedloop.engine.maths`) and sums K(gamma)
vertex by vertex; the noise is the same bits in both."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from numba import typeof
from numpy.testing import assert_allclose

import slipbench
from slipbench.closedloop.controllers import make_controller, registry
from slipbench.closedloop.controllers.base import ControllerContext
from slipbench.closedloop.simulate import run_noise, simulate
from slipbench.closedloop.traces import ESTIMATOR_SUM_COLUMNS, sum_index
from slipbench.experiments.prepare import prepare

from ...conftest import PAPER_YAML

FIELDS = ("pose", "e_true", "e_meas", "slip_est", "u", "cmd", "wheels", "motor")


@pytest.fixture(scope="module")
def gains(paper_synth):
    return paper_synth


def _both(gains, name, runs=8, overrides=None, noise=None, first=0, tolerance=math.inf):
    """The numpy loop and the kernel on the same runs; ``noise(steps, runs)`` the noise both
    are given, or None: each draws its own (the kernel in its loop); ``tolerance`` the delta*
    a slip estimator's bound is scored against."""
    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 20.0, **(overrides or {})})
    prep = prepare(cfg, [name])
    sc = prep.scenario
    ctrl = make_controller(name, prep.controllers[name], ControllerContext.from_gains(gains))
    z = None if noise is None else noise(sc.steps, runs)
    spec = sc.metric_spec(gains.P, prep.spec.error_max, tolerance)
    kw = {"noise": z, "metric_spec": spec, "first": first}
    ref = simulate(dataclasses.replace(sc, engine="numpy"), ctrl, runs, 3, **kw)
    comp = simulate(dataclasses.replace(sc, engine="compiled"), ctrl, runs, 3, **kw)
    return ref, comp


#: The engines' contract: relative difference of every trace sample and every streamed sum.
RTOL = 1e-12


def _close(a, b, rtol, what, axis=None):
    """|b - a| <= rtol max(|a|, the largest finite |a| of its trace or sum column)."""
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=what)
    np.testing.assert_array_equal(np.isinf(a), np.isinf(b), err_msg=what)
    finite = np.isfinite(a)
    a, b = np.where(finite, a, 0.0), np.where(finite, b, 0.0)
    top = np.abs(a).max(axis=axis, keepdims=axis is not None, initial=0.0)
    scale = np.maximum(np.abs(a), top)
    bad = np.abs(b - a) > rtol * scale
    assert not bad.any(), (what, np.abs(b - a)[bad].max(), scale[bad].min())


def _close_with_an_estimator(ref, comp, rtol):
    """The sums of a slip estimator's runs.  The estimate feeds back through the law, so the
    engines' traces drift apart by up to ~5e-14 of their scale over 200 samples (the oracle's
    estimate does not depend on the pose: ~1e-15).  A sum that is one sample of a trace (the
    final error ``last_e_*``) or of a difference of two (``max_abs_slip_error``, of
    ``i_est - i``: ~0.01 where both are ~0.3) is therefore held to its trace's scale, not
    to its column's: ``rtol max|trace|``; the root of the summed squared slip error, by the
    triangle inequality, to ``rtol max|i_est| sqrt(count)``; every other sum to the
    contract."""
    a, b = ref.sums.values, comp.sums.values
    slip_scale = rtol * np.nanmax(np.abs(ref.slip_est))
    scales = {"max_abs_slip_error": slip_scale}
    for c, axis in zip(("x", "y", "theta"), range(3), strict=True):
        scales[f"last_e_{c}"] = rtol * np.nanmax(np.abs(ref.e_true[..., axis]))
    held = [sum_index(name) for name in scales]
    rest = np.delete(np.arange(a.shape[1]), held)
    _close(a[:, rest], b[:, rest], rtol, "sums", axis=0)
    for name, scale in scales.items():
        i = sum_index(name)
        assert (np.abs(b[:, i] - a[:, i]) <= scale).all(), (name, np.abs(b[:, i] - a[:, i]))
    sq = ESTIMATOR_SUM_COLUMNS.index("sq_slip_error")
    rest = np.delete(np.arange(len(ESTIMATOR_SUM_COLUMNS)), sq)
    a, b = ref.sums.estimator, comp.sums.estimator
    _close(a[:, rest], b[:, rest], rtol, "estimator sums", axis=0)
    count = 2 * a[:, ESTIMATOR_SUM_COLUMNS.index("slip_samples")]
    diff = np.abs(np.sqrt(b[:, sq]) - np.sqrt(a[:, sq]))
    assert (diff <= slip_scale * np.sqrt(count)).all(), ("sq_slip_error", diff)


def _assert_same(ref, comp, rtol=RTOL):
    for f in FIELDS:
        a, b = getattr(ref, f), getattr(comp, f)
        assert a.shape == b.shape, f
        _close(a, b, rtol, f)
    np.testing.assert_array_equal(comp.slip_clipped, ref.slip_clipped)
    np.testing.assert_array_equal(comp.diverged_at, ref.diverged_at)
    # the kernel streams the per-run sums; the reference computes them from the full traces
    np.testing.assert_array_equal(comp.sums.diverged_at, ref.sums.diverged_at)
    if ref.slip_bound is None:  # the oracle
        _close(ref.sums.values, comp.sums.values, rtol, "sums", axis=0)
        assert comp.slip_bound is None
        assert comp.sums.estimator is None
    else:  # a slip estimator's bound and its streamed sums
        _close(ref.slip_bound, comp.slip_bound, rtol, "slip_bound")
        _close_with_an_estimator(ref, comp, rtol)
    if ref.lateral_skid is None:  # the kinematic plant: the slip is the scenario's, shared
        assert comp.lateral_skid is None
        assert comp.sums.physics is None
        return
    for f in ("slip", "lateral_skid"):  # a physical plant's measured traces
        _close(getattr(ref, f), getattr(comp, f), rtol, f)
    np.testing.assert_array_equal(comp.slip_outside, ref.slip_outside)
    _close(ref.sums.physics, comp.sums.physics, rtol, "physics sums", axis=0)


#: lmi_fixed needs a Gamma where one gain for all vertices is feasible (the paper's is not).
NARROW = {
    "design.slip": [0.1, 0.15],
    "simulation.slip": {"kind": "constant", "value": [0.12, 0.12]},
}


@pytest.fixture(scope="module")
def narrow():
    """The design on :data:`NARROW`, solved once for the module."""
    return slipbench.synthesize(slipbench.load_config(PAPER_YAML, NARROW))


def _both_designed(gains, narrow, name, overrides=None):
    """:func:`_both` on the design ``name`` runs with: lmi_fixed on :data:`NARROW`'s."""
    if name == "lmi_fixed":
        return _both(narrow, name, overrides={**NARROW, **(overrides or {})})
    return _both(gains, name, overrides=overrides)


@pytest.mark.parametrize("name", registry.names())
def test_the_kernel_reproduces_the_numpy_loop_for_every_controller(gains, narrow, name):
    _assert_same(*_both_designed(gains, narrow, name))


#: Every imperfection of the plant on (issue 21): delay, lag (with its default sub-steps),
#: a ramp that binds, and wheel base and radius error.
IMPERFECT = {
    "robot.input_delay": 2,
    "robot.motor_time_constant": 0.15,
    "robot.max_wheel_accel": 1.0,
    "simulation.model_error": {"wheel_base": 0.06, "wheel_radius": [0.04, -0.03]},
}


@pytest.mark.parametrize("name", registry.names())
def test_the_kernel_reproduces_the_numpy_loop_with_every_imperfection_on(gains, narrow, name):
    ref, comp = _both_designed(gains, narrow, name, IMPERFECT)
    _assert_same(ref, comp)
    assert not np.array_equal(ref.motor, ref.wheels)  # the plant is not the ideal one


DIVERGING = {
    **IMPERFECT,
    "robot.input_delay": 15,
    "robot.motor_time_constant": 0.3,
    "simulation.initial_error": [1.5, -1.5, 0.5],
}


@pytest.mark.parametrize(
    ("name", "plant"),
    [
        ("adaptive", {"simulation.substeps": 3}),  # sub-steps without lag
        ("adaptive", {"robot.motor_time_constant": 0.3, "simulation.substeps": 1}),
        ("adaptive", {"robot.input_delay": 1, "robot.max_wheel_accel": 0.5}),
        ("canudas", DIVERGING),
    ],
    ids=["substeps", "lag-one-step", "delay-ramp", "diverging"],
)
def test_the_engines_agree_on_each_imperfection_alone_and_when_runs_diverge(gains, name, plant):
    ref, comp = _both(gains, name, runs=16 if plant is DIVERGING else 8, overrides=plant)
    _assert_same(ref, comp)
    if plant is DIVERGING:  # runs stop at different samples, mid-delay-line
        assert ref.diverged.all()
        assert len(set(ref.diverged_at)) > 1


#: The traction plant (issue 32) on a floor where wheels grip, spin and skid: mu 1 with rolling
#: resistance, and a wet patch (mu 0.3, sand-like drag) the paper's path crosses.
TRACTION = {
    "simulation.plant": "traction",
    "simulation.terrain": {
        "friction": 1.0,
        "rolling_resistance": 0.01,
        "patches": [{"region": [2.0, 6.0, -2.0, 8.0], "friction": 0.3, "rolling_resistance": 0.05}],
    },
}


@pytest.mark.parametrize("name", registry.names())
def test_the_kernel_reproduces_the_numpy_loop_on_the_traction_plant(gains, narrow, name):
    # measured: <= 1.5e-13 relative for every law (the LTV laws' command steps spin the
    # wheels on the patch: slips up to 13, skids of 0.14 m/s)
    ref, comp = _both_designed(gains, narrow, name, TRACTION)
    _assert_same(ref, comp)
    assert np.nanmax(ref.lateral_skid) > 0.0  # the patch makes it skid


@pytest.mark.parametrize(
    ("name", "plant"),
    [
        ("canudas", {**TRACTION, **IMPERFECT}),  # every imperfection before the physics
        ("slip_compensated", {**TRACTION, "simulation.substeps": 3}),
        ("canudas", {"simulation.plant": "traction", "simulation.terrain": {"friction": 0.1}}),
    ],
    ids=["imperfect", "substeps", "ice-diverging"],
)
def test_the_engines_agree_on_the_traction_plant_with_imperfections_and_divergence(
    gains, name, plant
):
    ref, comp = _both(gains, name, overrides=plant)
    _assert_same(ref, comp)
    if "friction" in plant["simulation.terrain"] and plant["simulation.terrain"]["friction"] < 1:
        assert ref.diverged.all()  # the paper's turns ask for 0.21 g: on ice canudas slides off


def test_each_plant_has_its_own_kernel_specialisation(gains):
    # the kinematic plant's kernel does not compile the traction plant's code, and the
    # background compile (kernel.signatures) covers both
    from slipbench.closedloop.engine import kernel
    from slipbench.closedloop.simulate import initial_pose

    sigs = kernel.signatures()
    for over, cls in (({}, kernel.KernelScenario), (TRACTION, kernel.TractionScenario)):
        cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 1.0, **over})
        prep = prepare(cfg, ["canudas"])
        sc = prep.scenario
        law = make_controller(
            "canudas", prep.controllers["canudas"], ControllerContext.from_gains(gains)
        ).kernel_law()
        spec = sc.metric_spec(gains.P, prep.spec.error_max)
        pose0 = initial_pose(sc.ref_poses[0], sc.initial_error)
        args = kernel.arguments(law, sc, sc.slip, None, pose0, spec, 1, 2, 0)
        assert type(args[1]) is cls
        assert kernel.signature(args) in sigs
        assert kernel.signature(args) == kernel.signature(
            kernel.example_arguments("canudas", cls is kernel.TractionScenario)
        )


def test_random_walk_slip_per_run(gains):
    over = {"simulation.slip": {"kind": "random_walk", "start": [0.2, 0.2], "step_std": 0.05}}
    _assert_same(*_both(gains, "adaptive", overrides=over))
    _assert_same(*_both(gains, "adaptive", overrides=over, noise=lambda n, r: run_noise(3, r, n)))


@pytest.mark.parametrize("name", ["canudas", "adaptive_lp"])
def test_noise_computed_in_the_kernel_is_the_noise_the_numpy_loop_draws(gains, name):
    # the kernel's own normals (no noise array) against the numpy loop's run_noise, for runs
    # 1000 .. 1007 of a chunked Monte Carlo; and the kernel given run_noise as an array
    ref, comp = _both(gains, name, first=1000)
    _assert_same(ref, comp)
    _, given = _both(gains, name, noise=lambda steps, runs: run_noise(3, runs, steps, 1000))
    _assert_same(comp, given, rtol=0.0)


def test_divergence_at_sample_0_and_nan_injection(gains):
    ref, comp = _both(gains, "canudas", overrides={"simulation.initial_error": [6.0, 0.0, 0.0]})
    assert (ref.diverged_at == 0).all()
    _assert_same(ref, comp)

    def poisoned(steps, runs):
        z = run_noise(4, runs, steps)
        z[50, 0, 0] = np.nan  # a NaN position measurement in run 0
        z[80, 1, 3] = np.inf  # an infinite slip estimate in run 1
        return z

    ref, comp = _both(gains, "adaptive", noise=poisoned)
    _assert_same(ref, comp)
    assert ref.diverged_at[0] <= 51


def test_one_and_two_threads_give_identical_traces(gains):
    import numba

    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        _, one = _both(gains, "adaptive_lp", runs=16)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        _, two = _both(gains, "adaptive_lp", runs=16)
    finally:
        numba.set_num_threads(before)
    _assert_same(one, two, rtol=0.0)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_keeping_few_traces_scores_every_run_the_same(gains, engine):
    from slipbench.closedloop.metrics import per_run_metrics

    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 10.0})
    prep = prepare(cfg, ["adaptive"])
    sc = dataclasses.replace(prep.scenario, engine=engine)
    ctrl = make_controller(
        "adaptive", prep.controllers["adaptive"], ControllerContext.from_gains(gains)
    )
    metric_spec = sc.metric_spec(gains.P, prep.spec.error_max)
    z = run_noise(5, 12, sc.steps)
    full = simulate(sc, ctrl, 12, 5, noise=z, metric_spec=metric_spec)
    few = simulate(sc, ctrl, 12, 5, noise=z, metric_spec=metric_spec, keep=2)
    assert few.runs == 2
    assert few.sums.runs == 12
    np.testing.assert_array_equal(few.e_true, full.e_true[:, :2])
    np.testing.assert_array_equal(few.sums.values, full.sums.values)
    m_few, m_full = per_run_metrics(few, metric_spec), per_run_metrics(full, metric_spec)
    for name in m_full:
        if name != "step_time_us":
            np.testing.assert_array_equal(m_few[name], m_full[name], err_msg=name)
    with pytest.raises(ValueError, match="metric_spec"):
        simulate(sc, ctrl, 12, 5, noise=z, keep=2)


def test_traces_say_which_engine_ran_and_a_law_the_kernel_cannot_run_falls_back(gains):
    from slipbench.closedloop.controllers.adaptive import AdaptiveLP

    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 2.0})
    sc = dataclasses.replace(prepare(cfg, ["adaptive"]).scenario, engine="compiled")
    fast = AdaptiveLP(gains.gains, gains.vertices, 0.5, sample_time=0.1)
    slow = AdaptiveLP(gains.gains, gains.vertices, 0.5, sample_time=0.1, solver="highs")
    assert simulate(sc, fast, 1, 0).engine == "compiled"
    assert slow.kernel_law() is None
    assert simulate(sc, slow, 1, 0).engine == "numpy"
    assert simulate(dataclasses.replace(sc, engine="numpy"), fast, 1, 0).engine == "numpy"


def test_every_controller_gives_the_kernel_the_argument_types_of_its_law(gains, narrow):
    # one compiled specialisation per kernel law: a new type would compile the kernel again
    from slipbench.closedloop.engine import laws

    types = {}
    for name in registry.names():
        design = narrow if name == "lmi_fixed" else gains
        prep = prepare(slipbench.load_config(PAPER_YAML), [name])
        context = ControllerContext.from_gains(design)
        law = make_controller(name, prep.controllers[name], context).kernel_law()
        assert law is not None, name
        assert type(law) is laws.law_class(type(law).law), name
        types.setdefault(type(law).law, set()).add(typeof(law))
    assert all(len(t) == 1 for t in types.values()), types
    assert typeof(laws.KernelLaw.of("canudas")) != typeof(laws.KernelLaw.of("adaptive"))
    assert set(types) <= set(laws.kinds())


def test_a_watch_that_disagrees_with_the_scenario_is_refused(gains):
    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 2.0})
    prep = prepare(cfg, ["canudas"])
    sc = prep.scenario
    ctrl = make_controller(
        "canudas", prep.controllers["canudas"], ControllerContext.from_gains(gains)
    )
    metric_spec = sc.metric_spec(gains.P, prep.spec.error_max)._replace(divergence_limit=1.0)
    with pytest.raises(ValueError, match="differs"):
        simulate(sc, ctrl, 2, 0, metric_spec=metric_spec)


class FirstCallsSlow:
    """The kernel's dispatcher, with the costs numba pays once made long and certain: the
    first compile (or cache load) and the first call each sleep :data:`SLOW` seconds."""

    SLOW = 1.0

    def __init__(self, dispatcher):
        self.dispatcher = dispatcher
        self.compiled = self.called = False

    def compile(self, sig):
        if not self.compiled:
            time.sleep(self.SLOW)
            self.compiled = True
        return self.dispatcher.compile(sig)

    def __call__(self, *args):
        if not self.compiled:
            self.compile(tuple(typeof(a) for a in args))
        if not self.called:
            time.sleep(self.SLOW)
            self.called = True
        return self.dispatcher(*args)


@pytest.mark.parametrize("warm", [True, False])
def test_step_time_excludes_the_kernels_compile_cache_load_and_first_call(gains, monkeypatch, warm):
    # `make demo` on a fresh clone printed 1376 us per step for the first controller of a
    # compare (its time included the kernel's cache load) against 0.1-0.6 us for the others.
    # warm=False removes the warm-up, to show that the test sees the difference.
    from slipbench.closedloop.engine import kernel

    slow = FirstCallsSlow(kernel.kernel)
    monkeypatch.setattr(kernel, "kernel", slow)
    if not warm:
        monkeypatch.setattr(kernel, "ready", lambda *args: None)
    cfg = slipbench.load_config(PAPER_YAML, {"trajectory.duration": 2.0})
    prep = prepare(cfg, ["canudas"])
    sc = dataclasses.replace(prep.scenario, engine="compiled")
    ctrl = make_controller(
        "canudas", prep.controllers["canudas"], ControllerContext.from_gains(gains)
    )
    tr = simulate(sc, ctrl, 1, 0)
    assert tr.engine == "compiled"
    assert slow.called
    if warm:
        assert tr.controller_s < 0.5 * slow.SLOW
    else:
        assert tr.controller_s >= slow.SLOW


def test_the_vector_width_is_read_from_packed_double_arithmetic():
    from slipbench.closedloop.engine.kernel import vector_width

    ymm = "\tvmulpd\t%ymm1, %ymm2, %ymm3\n" * 40
    zmm_moves = "\tvmovupd\t%zmm0, (%rax)\n" * 100  # zeroing memory is not arithmetic
    scalar = "\tvmulsd\t%xmm1, %xmm2, %xmm3\n" * 100
    assert vector_width(ymm + zmm_moves + scalar) == 4
    assert vector_width("\tvfmadd231pd\t%zmm1, %zmm2, %zmm3\n" * 40 + ymm) == 8
    assert vector_width(scalar + "\tvaddpd\t%xmm1, %xmm2, %xmm3\n" * 40) == 2
    assert vector_width(scalar + zmm_moves) == 1


#: Sensors that take every path of the kernel's sensors and estimators: a biased gyro slower
#: than the control rate (stale samples), a speed source at 5 Hz, two samples late (the
#: estimators' history, the sensors' pipe), that drops a fifth of its values.
LATE_SENSORS = {
    "simulation.sensors": {
        "gyro": {"rate": 7.0, "bias": 0.002},
        "speed_source": {"rate": 5.0, "latency": 2, "dropout": 0.2},
    }
}
ESTIMATOR_PLANTS = {
    "kinematic": {},
    "late-sensors": LATE_SENSORS,
    "imperfect": IMPERFECT,
    "substeps-lag": {"robot.motor_time_constant": 0.3, "simulation.substeps": 3},
    # slips jump on the patch: the interval assumes rho = 5 /s (0.5 a sample)
    "traction": {**TRACTION, "simulation.estimator_options.slip_rate": 5.0},
    "traction-late": {**TRACTION, **LATE_SENSORS, "simulation.estimator_options.slip_rate": 5.0},
}


#: The delta* each case's bounds are scored against: about their median (measured), so that
#: both sides of ``bound_within`` are tested; None: the interval on the late sensors with
#: rho = 5 /s keeps one wheel at its a-priori half-range plus rho T_m (1.5) in every sample.
TOLERANCES = {
    ("ekf", "late-sensors"): 0.1,
    ("ekf", "traction-late"): 0.1,
    ("interval", "late-sensors"): 0.28,
    ("interval", "traction"): 0.59,
    ("interval", "traction-late"): None,
}


@pytest.mark.parametrize("plant", list(ESTIMATOR_PLANTS))
@pytest.mark.parametrize("estimator", ["ekf", "interval"])
def test_the_kernel_runs_the_slip_estimators_as_the_numpy_loop(gains, estimator, plant):
    over = {"simulation.estimator": estimator, **ESTIMATOR_PLANTS[plant]}
    default = 0.072 if estimator == "ekf" else 0.127
    tolerance = TOLERANCES.get((estimator, plant), default)
    ref, comp = _both(gains, "adaptive", overrides=over, tolerance=tolerance or 0.1)
    assert comp.engine == "compiled"
    _assert_same(ref, comp)
    assert ref.slip_bound is not None
    e = dict(zip(ESTIMATOR_SUM_COLUMNS, comp.sums.estimator.T, strict=True))
    if tolerance is None:
        assert_allclose(comp.slip_bound[1:].max(axis=-1), 1.5, rtol=1e-12)
        return
    assert e["bound_within"].sum() > 0  # delta* splits the samples: both counts are tested
    assert (e["bound_within"] < e["bound_samples"]).any()


@pytest.mark.parametrize("estimator", ["ekf", "interval"])
def test_the_engines_agree_on_an_estimator_when_runs_diverge_and_on_given_noise(gains, estimator):
    over = {"simulation.estimator": estimator, **DIVERGING}
    ref, comp = _both(gains, "canudas", runs=16, overrides=over, tolerance=0.05)
    _assert_same(ref, comp)
    assert ref.diverged.all()
    assert np.isnan(comp.slip_bound[-1]).all()  # no bound after a stop
    # the sensors' noise is the seed's whatever noise array the loop is given
    over = {"simulation.estimator": estimator, **LATE_SENSORS}
    _, own = _both(gains, "adaptive", overrides=over, first=1000)
    ref, given = _both(
        gains, "adaptive", overrides=over, noise=lambda n, r: run_noise(3, r, n, 1000), first=1000
    )
    _assert_same(ref, given)
    _assert_same(own, given, rtol=0.0)


@pytest.mark.parametrize(
    ("sensors", "median"), [({}, 0.1), (LATE_SENSORS, 0.3)], ids=["default", "late-sensors"]
)
def test_a_kernel_interval_run_holds_the_true_slip_in_every_sample(gains, sensors, median):
    # the sensors' errors are bounded (gyro and speed noise clipped, encoders one count) and
    # the paper's slips move by at most 0.006 a sample (the interval assumes rho T_m = 0.05)
    over = {"trajectory.duration": 30.0, "simulation.estimator": "interval", **sensors}
    prep = prepare(slipbench.load_config(PAPER_YAML, over), ["slip_compensated"])
    sc = dataclasses.replace(prep.scenario, engine="compiled")
    context = ControllerContext.from_gains(gains)
    ctrl = make_controller("slip_compensated", prep.controllers["slip_compensated"], context)
    spec = sc.metric_spec(gains.P, prep.spec.error_max, 0.05)
    tr = simulate(sc, ctrl, 2000, 11, metric_spec=spec, keep=50)
    assert tr.engine == "compiled"
    assert np.isfinite(tr.slip_bound).all()  # never contradicted, never stopped
    assert (np.abs(tr.slip_est - tr.slip) <= tr.slip_bound).all()
    e = dict(zip(ESTIMATOR_SUM_COLUMNS, tr.sums.estimator.T, strict=True))
    assert (e["bound_exceeded"] == 0).all()  # every run, kept or not
    assert (e["bound_void"] == 0).all()
    assert (e["bound_scored"] == sc.steps).all()
    # informative, far inside [-1, 1] (measured: 0.095 on the default sensors, 0.23 on the
    # late and lossy ones)
    assert np.median(tr.slip_bound[20:]) < median


def test_keeping_few_traces_streams_the_estimator_sums_of_every_run(gains):
    cfg = slipbench.load_config(
        PAPER_YAML, {"trajectory.duration": 10.0, "simulation.estimator": "ekf"}
    )
    prep = prepare(cfg, ["adaptive"])
    sc = dataclasses.replace(prep.scenario, engine="compiled")
    ctrl = make_controller(
        "adaptive", prep.controllers["adaptive"], ControllerContext.from_gains(gains)
    )
    spec = sc.metric_spec(gains.P, prep.spec.error_max, 0.05)
    full = simulate(sc, ctrl, 70, 5, metric_spec=spec)  # two blocks of runs
    few = simulate(sc, ctrl, 70, 5, metric_spec=spec, keep=3)
    np.testing.assert_array_equal(few.slip_bound, full.slip_bound[:, :3])
    np.testing.assert_array_equal(few.sums.estimator, full.sums.estimator)
    assert few.sums.estimator.shape == (70, len(ESTIMATOR_SUM_COLUMNS))
