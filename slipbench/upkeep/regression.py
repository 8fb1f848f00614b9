"""Regression against stored results, by what is unique: the same verdict on every CPU.

Why not element by element
--------------------------
The optimal value ``mu`` of problem (40) is unique; its minimiser ``(P, K_j)`` is not (the
optimum is flat), and the interior-point iterates depend on the order of floating-point sums in
OpenBLAS, which picks its kernels per CPU.  Measured on one machine under
``OPENBLAS_CORETYPE`` = Haswell, Sandybridge, Nehalem and Prescott against its own kernels
(8 stored cases, 2026-12-22): ``mu`` agrees to 1.4e-7, the gains differ by up to 9 % (paper,
Nehalem), the settings-ladder rung that succeeded differs in 10 of the 32 pairs, and the
closed-loop metrics of the scheduled laws from freshly solved gains move by up to 3.9e-2
(``adaptive_lp.virtual_tv``).  So a case compares three things, each at a tolerance that holds
across CPUs (docs/guide/reliability.md has the measured table):

1. **The design** (:data:`MU_RTOL`, :data:`CERTIFICATE_TOLERANCES`): ``mu`` (relative 1e-6),
   the status, whether it is certified, the solver, the unscheduled design's status and
   ``mu``, and the certificate's rows: every verdict, and the figures the optimum determines
   at 10x their measured spread (the Lyapunov rows' figures are round-off of the solver, only
   their verdict is compared).
   The rung is recorded, not compared (it moves with the CPU).
2. **The closed loop from the stored gains** (:data:`STORED_GAINS_RTOL`): the store holds the
   gains it was made with; they are certified again with numpy (a store whose gains no longer
   certify is refused) and simulated with the stored seed and runs.  This is the simulation on
   its own and deterministic: the kernel uses no libm (its sin/cos/log are the polynomials of
   :mod:`~slipbench.closedloop.engine.maths`) and no fast-math, so LLVM may vectorise but not
   reassociate; the numpy engine uses the same polynomials and IEEE elementwise operations,
   but the LTV laws' Riccati recursions go through LAPACK/BLAS, whose sums follow the CPU
   (measured: 5e-15 relative).  The two engines agree to 1e-12
   (their contract).  Hence 1e-9 relative: above every round-off, below any change of a law.
3. **The closed loop from the fresh gains** (:data:`FRESH_GAINS_RTOL`): the same metrics from
   the gains solved now, at 10x the spread measured across CPUs, per metric (the laws that read
   no LMI gain give the same numbers as in 2; a fresh solve equal to the stored gains bit for
   bit is not simulated twice).

A metric the stored case does not have (added to the package after the case was stored) is
not compared, so adding a metric does not mean re-storing every case; ``--update`` stores it.
A stored metric the package no longer computes is a drift (``gone``).

A case of a physical plant (``simulation.plant: mujoco``) records its plant in the snapshot
(``"plant"``, absent for the kinematic cases, whose files are as they were) and its metrics
are held to :data:`PLANT_RTOL` instead of 2.'s round-off tolerance: its simulation is
MuJoCo's, whose constraint solver stops at its own tolerance and whose contacts amplify a
last-bit difference of libm or of numpy's SIMD kernels (which follow the CPU) more than the
kinematic loop does.  Such cases live in their own store, ``tests/regression/physics``
(:data:`PHYSICS_STORE`): ``slipbench regress`` without arguments runs the kinematic store, which
needs no optional extra; the second test tier runs the MuJoCo case.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slipbench.closedloop.metrics import TIMING_METRICS
from slipbench.config import Config, load_config
from slipbench.errors import ArtifactError, UsageError
from slipbench.experiments.compare import simulate_compare
from slipbench.experiments.obtain import certified_gains, solve
from slipbench.experiments.prepare import Prepared, prepare
from slipbench.experiments.requests import MonteCarlo, Record
from slipbench.io import json_text, write_text

__all__ = [
    "CERTIFICATE_TOLERANCES",
    "DEFAULT_RUNS",
    "DEFAULT_STORE",
    "FRESH_GAINS_RTOL",
    "MU_RTOL",
    "PHYSICS_STORE",
    "PLANT_RTOL",
    "SCHEMA",
    "STORED_GAINS_RTOL",
    "TOLERANCES",
    "CaseResult",
    "Drift",
    "compare_snapshots",
    "read_store",
    "regress",
    "run_cases",
    "snapshot",
    "stored_gains",
]

SCHEMA = "slipbench.regression/2"
#: Schemas this version refuses, with what to do (one line).
OLD_SCHEMAS = {
    "slipbench.regression/1": "compared gains element by element, which holds on one kind of "
    "CPU only; re-store it with `slipbench regress --update CONFIG`",
}
#: Where the stored cases live, relative to the repository root.
DEFAULT_STORE = Path("tests/regression")
#: Runs per case when a case is stored for the first time.
DEFAULT_RUNS = 5

#: Relative tolerance of ``mu`` and of the unscheduled design's ``mu_fixed`` (unique optima).
MU_RTOL = 1e-6
#: Absolute tolerances of the certificate's figures (None: recorded, the verdict only): 10x the
#: largest spread measured across the CPU kinds (module docstring), rounded up.
CERTIFICATE_TOLERANCES: dict[str, float | None] = {
    "lyapunov_vertex_max_eig": None,
    "lyapunov_interior_max_eig": None,
    "spectral_radius_max": 5e-4,
    "input_margin_min": 2e-3,
    "input_lower_margin_min": 2e-4,
    "state_margin_min": 5e-5,
    "performance_max_level": 2e-8,
}
#: Relative tolerance of a metric simulated from the stored gains (absolute floor 1e-12).
STORED_GAINS_RTOL = 1e-9
_METRIC_ATOL = 1e-12
#: Relative tolerance, per metric, of a metric simulated from freshly solved gains: 10x the
#: largest relative spread measured across the CPU kinds (module docstring), rounded up.
#: Metrics that did not move (fractions, the initial error) get :data:`FRESH_GAINS_FLOOR`
#: as an absolute tolerance: one sample of one run of a stored case is ~3e-4.
FRESH_GAINS_RTOL: dict[str, float] = {
    "virtual_tv": 0.4,
    "rms_e_theta": 0.3,
    "iae_e_y": 0.3,
    "final_error_norm": 0.3,
    "rms_e_y": 0.06,
    "wheel_tv": 0.04,
    "rms_e_x": 0.03,
    "max_abs_e_theta": 6e-3,
    "max_abs_e_x": 2e-3,
}
FRESH_GAINS_FLOOR = 1e-3
#: Relative tolerance (absolute floor :data:`PLANT_ATOL`) of every metric of a physical
#: plant's case, from the stored gains and from fresh ones alike (the larger of this and the
#: fresh-gains one).  Measured on the stored MuJoCo case (configs/mujoco.yaml, 3 runs,
#: 2026-12-22): its runs started 1e-12 m off their initial pose move a metric by at most
#: 9.4e-12 relative, 1e-8 m off by 3.0e-7 (ltv_unicycle.lateral_skid_max); so 1e-6 holds for
#: any difference below ~3e-8 m of state (round-off, libm, the solver's last iterations) and
#: not for a change of the plant or of a law.
PLANT_RTOL = {"mujoco": 1e-6}
PLANT_ATOL = 1e-9
#: The store of the physical plants' cases (needs their optional extras to run).
PHYSICS_STORE = DEFAULT_STORE / "physics"
#: What ``slipbench regress`` prints as its tolerances.
TOLERANCES = {
    "mu": MU_RTOL,
    "metrics from stored gains": STORED_GAINS_RTOL,
    "metrics from fresh gains": max(FRESH_GAINS_RTOL.values()),
}
#: Wall-clock timings are not regressed.
EXCLUDED_METRICS = TIMING_METRICS


# ---------------------------------------------------------------------------- snapshots


def _metrics(prep: Prepared, gains, runs: int, seed: int) -> dict:
    cmp = simulate_compare(prep, gains, MonteCarlo(runs, seed), Record(traces=1, bands=False))
    return {
        ctrl: {m: s.mean for m, s in table.items() if m not in EXCLUDED_METRICS}
        for ctrl, table in cmp.summaries.items()
    }


def _design(gains) -> dict:
    """The design's unique quantities and verdicts (what :func:`compare_snapshots` compares)."""
    cert = gains.certificate
    fixed = gains.fixed
    return {
        "mu": gains.mu,
        "status": gains.status,
        "certified": bool(cert.passed),
        "solver": gains.solver,
        "rung": len(gains.attempts),
        "attempt": gains.attempts[-1] if gains.attempts else "",
        "fixed_status": fixed.status if fixed is not None else "not solved",
        "mu_fixed": float(fixed.mu) if fixed is not None and fixed.certified else None,
        "certificate": {c.label: bool(c.passed) for c in cert.checks() if c.passed is not None},
        "figures": {k: getattr(cert, k) for k in CERTIFICATE_TOLERANCES},
    }


def _arrays(gains) -> dict:
    """The numbers the closed loop reads, as stored (JSON floats round-trip exactly)."""
    fixed = gains.fixed
    out = {"mu": gains.mu, "P": gains.P.tolist(), "S": gains.S.tolist()}
    out["gains"] = gains.gains.tolist()
    if fixed is not None and fixed.certified:
        out["fixed"] = {
            "mu": float(fixed.mu),
            "P": fixed.P.tolist(),
            "S": fixed.S.tolist(),
            "gain": np.asarray(fixed.gain).tolist(),
        }
    return out


def snapshot(prep: Prepared, runs: int, seed: int, config_path: str, gains=None) -> dict:
    """Solve (unless ``gains`` is given), certify and simulate ``prep`` in memory; return the
    JSON-ready snapshot (schema :data:`SCHEMA`)."""
    if gains is None:
        gains = solve(prep, slip_analysis=False)  # the snapshot holds no slip figures
    out = {
        "schema": SCHEMA,
        "case": prep.name,
        "config": config_path,
        "runs": runs,
        "seed": seed,
        "design": _design(gains),
        "stored_gains": _arrays(gains),
        "metrics": _metrics(prep, gains, runs, seed),
    }
    plant = prep.config.simulation.plant
    if plant != "kinematic":  # the kinematic cases' files stay as they were
        out["plant"] = plant
    return out


def stored_gains(prep: Prepared, stored: dict, where: str = "store"):
    """The :class:`~slipbench.design.gains.CertifiedGains` of a stored case's gains, certified
    again with numpy for ``prep``'s design.

    Raises
    ------
    ArtifactError
        Missing or misshapen numbers, or gains that no longer pass the certificate.
    """
    from dataclasses import replace

    from slipbench.design.certificate import certify
    from slipbench.design.gains import FixedDesign
    from slipbench.design.synthesis import SynthesisResult

    spec = prep.spec
    try:
        arr = stored["stored_gains"]
        mu, P, S = float(arr["mu"]), np.array(arr["P"], float), np.array(arr["S"], float)
        K = np.array(arr["gains"], float)
        cert = certify(spec, P, mu, K)
    except (KeyError, TypeError, ValueError, np.linalg.LinAlgError) as exc:
        msg = f"{where}: its stored gains are not usable ({type(exc).__name__}: {exc})"
        raise ArtifactError(msg) from None
    if not cert.passed:
        msg = f"{where}: its stored gains no longer pass the certificate ({cert.failures[0]})"
        raise ArtifactError(msg)
    nan = float("nan")
    result = SynthesisResult(
        spec=spec, mu=mu, S=S, P=P, gains=K, Y=K, vertices=spec.vertices,
        solver=str(stored["design"].get("solver", "")), status="optimal", solver_options={},
        attempts=(), compile_s=nan, solve_s=nan, certificate_s=nan, total_s=nan,
        certificate=cert,
    )  # fmt: skip
    gains = certified_gains(prep, result)
    fixed = FixedDesign(str(stored["design"].get("fixed_status", "not solved")))
    if "fixed" in arr:
        try:
            f = arr["fixed"]
            fixed = FixedDesign(
                "certified", "", float(f["mu"]), np.array(f["P"], float),
                np.array(f["S"], float), np.array(f["gain"], float),
            )  # fmt: skip
            fcert = certify(spec, fixed.P, fixed.mu, fixed.gains(len(spec.vertices)))
        except (KeyError, TypeError, ValueError, np.linalg.LinAlgError) as exc:
            msg = f"{where}: its stored unscheduled gain is not usable ({exc})"
            raise ArtifactError(msg) from None
        if not fcert.passed:
            msg = f"{where}: its stored unscheduled gain no longer passes the certificate "
            msg += f"({fcert.failures[0]})"
            raise ArtifactError(msg)
        fixed = replace(fixed, certificate=fcert)
    return replace(gains, fixed=fixed)


def read_store(path: Path) -> dict:
    """A stored case; an unreadable file or another schema is an :class:`ArtifactError`."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        msg = f"{path}: not a readable regression file ({exc})"
        raise ArtifactError(msg) from exc
    schema = data.get("schema") if isinstance(data, dict) else None
    if schema in OLD_SCHEMAS:
        msg = f"{path}: schema {schema!r} {OLD_SCHEMAS[schema]}"
        raise ArtifactError(msg)
    if schema != SCHEMA:
        msg = f"{path}: schema {schema!r}, expected {SCHEMA!r}"
        raise ArtifactError(msg)
    needed = ("case", "config", "runs", "seed", "design", "stored_gains", "metrics")
    missing = [k for k in needed if k not in data]
    if missing or not isinstance(data["metrics"], dict) or not isinstance(data["design"], dict):
        msg = f"{path}: not a complete regression file (missing {', '.join(missing) or 'tables'})"
        raise ArtifactError(msg)
    return data


@dataclass(frozen=True)
class CaseResult:
    """One regression case: what was stored (None for a new case), what it gives now (the
    snapshot of the fresh solve), and every quantity that moved beyond its tolerance."""

    name: str
    config_path: Path
    stored: dict | None
    now: dict
    drifts: tuple[Drift, ...]


def run_cases(
    configs: Sequence[Path] | None,
    store: Path = DEFAULT_STORE,
    *,
    update: bool = False,
    runs: int = DEFAULT_RUNS,
) -> list[CaseResult]:
    """Run the regression cases: ``configs`` (each config loaded once), or every case in
    ``store``; with ``update`` the stored files are rewritten with the current results.

    Every stored file is read (and refused when damaged or of another schema) before any case
    is solved.

    Raises
    ------
    UsageError
        When a named case is not stored (and ``update`` is off), or the store is empty.
    ArtifactError
        A damaged store file, one of another schema, or stored gains that no longer certify.
    """
    store = Path(store)
    cases: list[tuple[Path, Config, dict | None, Path]] = []
    if configs:
        for cfg_path in configs:
            cfg = load_config(cfg_path)
            stored_path = store / f"{cfg.name}.json"
            if not stored_path.exists() and not update:
                msg = f"no stored case {stored_path} (run `slipbench regress --update {cfg_path}`)"
                raise UsageError(msg)
            stored = None
            if stored_path.exists():
                try:
                    stored = read_store(stored_path)
                except ArtifactError:
                    if not update:
                        raise
            cases.append((Path(cfg_path), cfg, stored, stored_path))
    else:
        files = sorted(store.glob("*.json"))
        if not files:
            msg = f"no stored cases in {store}"
            raise UsageError(msg)
        for f in files:
            data = read_store(f)
            cases.append((Path(data["config"]), load_config(data["config"]), data, f))
    out = []
    for cfg_path, cfg, stored, stored_path in cases:
        prep = prepare(cfg)
        n_runs = int(stored["runs"]) if stored else runs
        seed = int(stored["seed"]) if stored else cfg.simulation.seed
        now = snapshot(prep, n_runs, seed, cfg_path.as_posix())
        drifts: tuple[Drift, ...] = ()
        if stored is not None:
            replay = now["metrics"]
            if now["stored_gains"] != stored["stored_gains"]:
                replay = _metrics(prep, stored_gains(prep, stored, str(stored_path)), n_runs, seed)
            drifts = tuple(compare_snapshots(stored, now, replay))
        if update:
            write_text(store / f"{cfg.name}.json", json_text(now, indent=1) + "\n")
        out.append(CaseResult(cfg.name, cfg_path, stored, now, drifts))
    return out


# ---------------------------------------------------------------------------- comparison


@dataclass(frozen=True)
class Drift:
    """One quantity outside its tolerance (or present on one side only)."""

    case: str
    quantity: str
    stored: float
    now: float
    rel_change: float
    tolerance: float


#: A metric missing on one side (a stored null is a value: a non-finite one).
_ABSENT = object()


def _number(value) -> float:
    """A stored number as a float: the store writes a non-finite one as null (JSON has no NaN);
    a verdict or a word compares as 1.0 when equal, 0.0 when not (see :func:`_design_drifts`)."""
    return float("nan") if value is None else float(value)


def _rel(now: float, stored: float) -> float:
    if now == stored:
        return 0.0
    return abs(now - stored) / abs(stored) if stored != 0 else float("inf")


def _design_drifts(case: str, stored: dict, now: dict) -> list[Drift]:
    out: list[Drift] = []
    for key in ("mu", "mu_fixed"):
        s, n = stored.get(key), now.get(key)
        if s is None and n is None:
            continue
        s, n = _number(s), _number(n)
        if not abs(n - s) <= MU_RTOL * abs(s):
            out.append(Drift(case, key, s, n, _rel(n, s), MU_RTOL))
    for key in ("status", "certified", "solver", "fixed_status"):
        if stored.get(key) != now.get(key):
            out.append(Drift(case, f"{key} {stored.get(key)!r} -> {now.get(key)!r}", 1, 0, 1, 0))
    s_rows, n_rows = stored.get("certificate", {}), now.get("certificate", {})
    for label in sorted(set(s_rows) | set(n_rows)):
        if s_rows.get(label) != n_rows.get(label):
            what = f"certificate '{label}' passed {s_rows.get(label)} -> {n_rows.get(label)}"
            out.append(Drift(case, what, 1, 0, 1, 0))
    s_fig, n_fig = stored.get("figures", {}), now.get("figures", {})
    for key, tol in CERTIFICATE_TOLERANCES.items():
        if tol is None or key not in s_fig:
            continue
        s, n = _number(s_fig[key]), _number(n_fig.get(key))
        if not abs(n - s) <= tol:
            out.append(Drift(case, f"certificate {key} (abs.)", s, n, abs(n - s), tol))
    return out


def _metric_drifts(
    case: str, stored: dict, now: dict, source: str, plant: str | None = None
) -> list[Drift]:
    """Metrics of ``now`` off ``stored``; ``source`` is ``stored`` or ``fresh`` (the gains
    they were simulated from, which sets the tolerance), ``plant`` a physical plant's name
    (:data:`PLANT_RTOL`) or None."""
    plant_rtol = PLANT_RTOL.get(plant, 0.0) if plant is not None else 0.0
    out: list[Drift] = []
    for ctrl in sorted(set(stored) | set(now)):
        s_tab, n_tab = stored.get(ctrl, {}), now.get(ctrl, {})
        for metric in sorted(set(s_tab) | set(n_tab)):
            if metric not in s_tab and ctrl in stored:
                continue  # a metric newer than the stored case: not regressed until stored
            s, n = s_tab.get(metric, _ABSENT), n_tab.get(metric, _ABSENT)
            if source == "stored":
                rtol, atol = STORED_GAINS_RTOL, _METRIC_ATOL
            elif metric in FRESH_GAINS_RTOL:
                rtol, atol = FRESH_GAINS_RTOL[metric], _METRIC_ATOL
            else:
                rtol, atol = 0.0, FRESH_GAINS_FLOOR
            if plant_rtol:
                rtol, atol = max(rtol, plant_rtol), max(atol, PLANT_ATOL)
            name = f"{ctrl}.{metric} ({source} gains)"
            if s is _ABSENT or n is _ABSENT:
                s_v = np.nan if s is _ABSENT else _number(s)
                n_v = np.nan if n is _ABSENT else _number(n)
                what = "new" if s is _ABSENT else "gone"
                out.append(Drift(case, f"{ctrl}.{metric} ({what})", s_v, n_v, np.inf, rtol))
                continue
            s, n = _number(s), _number(n)
            if math.isnan(s) and math.isnan(n):
                continue
            if not abs(n - s) <= rtol * abs(s) + atol:
                out.append(Drift(case, name, s, n, _rel(n, s), rtol or atol))
    return out


def compare_snapshots(stored: dict, now: dict, replay: dict | None = None) -> list[Drift]:
    """Every quantity of ``now`` (a fresh solve's snapshot) that differs from ``stored`` by
    more than its tolerance.

    ``replay`` holds the metrics simulated from the stored gains (default: ``now``'s, i.e.
    the fresh gains were the stored ones bit for bit); they are compared at
    :data:`STORED_GAINS_RTOL`, ``now``'s at :data:`FRESH_GAINS_RTOL`.
    """
    case = str(stored.get("case", now.get("case")))
    plant = stored.get("plant")
    out = _design_drifts(case, stored["design"], now["design"])
    if plant != now.get("plant"):
        out.append(Drift(case, f"plant {plant!r} -> {now.get('plant')!r}", 1, 0, 1, 0))
    out += _metric_drifts(case, stored["metrics"], now["metrics"] if replay is None else replay,
                          "stored", plant)  # fmt: skip
    if replay is not None:
        # a metric that already failed from the stored gains is not reported a second time
        failed = {d.quantity.split(" ")[0] for d in out}
        out += [
            d
            for d in _metric_drifts(case, stored["metrics"], now["metrics"], "fresh", plant)
            if d.quantity.split(" ")[0] not in failed
        ]
    return out


def regress(
    configs: Sequence[Path | str] | None = None,
    store: Path | str = DEFAULT_STORE,
    *,
    update: bool = False,
    runs: int = DEFAULT_RUNS,
) -> list[CaseResult]:
    """Re-run synth and a fixed-seed compare per stored case (``configs``, or every case in
    ``store``) and compare with the stored results (:data:`~slipbench.api.REGRESSION_TOLERANCES`);
    ``update`` rewrites the stored files, ``runs`` is used for a new case.  Returns one
    ``CaseResult`` per case: ``.name``, ``.stored``, ``.now``, ``.drifts``
    (``run_cases``).

    Examples
    --------
    >>> import slipbench
    >>> [case.drifts for case in slipbench.regress(["configs/paper.yaml"])]  # doctest: +SKIP
    [()]
    """
    paths = [Path(c) for c in configs] if configs else None
    return run_cases(paths, Path(store), update=update, runs=runs)
