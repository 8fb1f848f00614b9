"""The physics study: what of the paper survives tyres on a floor (issue 32, items 4 and 6).

One matrix, every cell on the same Monte Carlo noise: designs (slip ranges of the config's
design) x plants x terrains x controllers.

* **Designs.** The config's ``design.slip`` and, by default, when that range excludes 0 and a
  range containing 0 was checked for this design
  (:data:`slipbench.experiments.slip_range.CHECKED`: ``[0, 0.25]`` for the paper's), that
  range too. Each is solved once, in memory (nothing is written to ``artifacts/``).
* **Plants.** ``kinematic`` (the paper's model (3), its slip ``simulation.slip``: no floor, one
  row per design), ``traction`` (the traction-limited kernel plant) and ``mujoco`` (the
  rigid-body robot; ``pip install 'slipbench[physics]'``), each physical one on every terrain.
* **Terrains.** :data:`TERRAINS`, by name: five uniform floors from dry concrete to ice, a
  floor with a low-friction patch across the paper's path, and sand-like rolling resistance.

Every cell's config is built and prepared (the scenario sampled, MuJoCo's presence checked)
before the first solve, so a bad input fails before any work.  :func:`plan_study` checks and
prepares, :meth:`StudyPlan.run` computes; neither prints.  :class:`PhysicsStudy` holds the
numbers and its views (:meth:`PhysicsStudy.value`, :meth:`PhysicsStudy.agreement`,
:meth:`PhysicsStudy.to_json`, :meth:`PhysicsStudy.write`: ``physics.md``, ``physics.csv``,
``physics.json``, drawn by :mod:`slipbench.report.physics`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from slipbench.config import Config, load_config, parse_config
from slipbench.errors import UsageError
from slipbench.experiments.requests import MonteCarlo, Record, pick

__all__ = [
    "AGREEMENT_METRICS",
    "BRAKING_SLIP",
    "DEFAULT_TERRAINS",
    "PLANTS",
    "SLIP_METRICS",
    "STUDY_METRICS",
    "TERRAINS",
    "TERRAIN_LABELS",
    "TRACE_RUNS",
    "Agreement",
    "Cell",
    "DesignCase",
    "Floor",
    "PhysicsStudy",
    "StudyPlan",
    "default_designs",
    "parse_names",
    "physics",
    "plan_study",
    "slip_statistics",
]


@dataclass(frozen=True)
class Floor:
    """A terrain of the study: its name, what it stands for, and its ``simulation.terrain``.

    Attributes
    ----------
    name : str
        The name ``--terrains`` takes.
    label : str
        What it stands for, in words.
    terrain : mapping
        The ``simulation.terrain`` section: ``friction`` mu [-], ``rolling_resistance``
        c_rr [-], ``patches`` (each ``region`` [x_lo, x_hi, y_lo, y_hi] [m], ``friction``).
    """

    name: str
    label: str
    terrain: Mapping

    def patch_share(self, ref_poses: np.ndarray) -> float:
        """The share of the reference poses ``ref_poses`` (N + 1, 3) [m, m, rad] that lie on
        one of the floor's patches (0 without patches)."""
        xy = np.asarray(ref_poses, dtype=float)[:, :2]
        on = np.zeros(xy.shape[0], dtype=bool)
        for p in self.terrain.get("patches", ()):
            x_lo, x_hi, y_lo, y_hi = p["region"]
            on |= (xy[:, 0] >= x_lo) & (xy[:, 0] <= x_hi) & (xy[:, 1] >= y_lo) & (xy[:, 1] <= y_hi)
        return float(on.mean())


#: The low-friction patch of ``patch``: a band of the floor the paper's path crosses from
#: 28.8 s on (35 % of its 60 s) [x_lo, x_hi, y_lo, y_hi] [m].
PATCH_REGION = (-1.0, 5.0, -11.0, -7.0)

#: The study's terrains by name, in table order (issue 32's list).
TERRAINS: dict[str, Floor] = {
    f.name: f
    for f in (
        Floor("dry", "dry concrete, mu 1", {"friction": 1.0}),
        Floor("damp", "damp concrete or gravel, mu 0.5", {"friction": 0.5}),
        Floor("wet_grass", "wet grass, mu 0.3", {"friction": 0.3}),
        Floor("snow", "packed snow, mu 0.2", {"friction": 0.2}),
        Floor("ice", "ice, mu 0.1", {"friction": 0.1}),
        Floor(
            "patch",
            "dry (mu 1) with a mu 0.2 patch across the path",
            {
                "friction": 1.0,
                "patches": [{"region": list(PATCH_REGION), "friction": 0.2}],
            },
        ),
        Floor(
            "sand",
            "sand-like: mu 0.5, rolling resistance 0.2",
            {"friction": 0.5, "rolling_resistance": 0.2},
        ),
    )
}

#: The terrains of a study not told which: grip, moderate friction and spinning tyres (the
#: MuJoCo cells are nearly all of a study's time; ``"all"`` names every one of
#: :data:`TERRAINS`).
DEFAULT_TERRAINS = ("dry", "wet_grass", "ice")

#: The plants of the study, in table order.
PLANTS = ("kinematic", "traction", "mujoco")
#: The terrains' names -> what each stands for (its ``simulation.terrain`` is in the user
#: guide's physics verdict and in the study's ``physics.json``).
TERRAIN_LABELS = {name: floor.label for name, floor in TERRAINS.items()}

#: Runs whose traces a cell's slip statistics (:data:`SLIP_METRICS`) pool: every run up to
#: this many (the traces of a cell are held until its statistics are taken).
TRACE_RUNS = 100
#: A measured slip below this is counted as braking (a skidding wheel), not creep [-].
BRAKING_SLIP = -0.01

#: The measured slip's statistics a physical plant's cell adds (name -> unit, description):
#: pooled over the samples and wheels of its first :data:`TRACE_RUNS` runs, diverged runs up
#: to their stop.
SLIP_METRICS: dict[str, tuple[str, str]] = {
    "slip_abs_p99": ("-", "99th percentile of |measured slip|"),
    "slip_above_fraction": ("-", "share of measured slips above design.slip's upper edge"),
    "slip_braking_fraction": (
        "-",
        f"share of measured slips below {BRAKING_SLIP:g} (braking or skidding wheels)",
    ),
}

#: The metrics each cell records (``compare``'s means over the runs that did not diverge, the
#: two shares of runs over every run; then :data:`SLIP_METRICS`), in table order.
STUDY_METRICS = (
    "rms_e_y",
    "rms_e_x",
    "slip_outside_range_fraction",
    *SLIP_METRICS,
    "lateral_skid_max",
    "diverged_fraction",
    "ellipsoid_exit_fraction",
    "slip_clip_fraction",
)

#: The metrics the traction plant is held against the MuJoCo plant by.
AGREEMENT_METRICS = (
    "rms_e_y",
    "rms_e_x",
    "slip_outside_range_fraction",
    "lateral_skid_max",
    "diverged_fraction",
)

#: Metrics traction and MuJoCo are compared by their difference: the shares [-] and the
#: skid speed [m/s] (about 0 on both where the tyres grip: a relative difference of two
#: creeps says nothing); the errors [m] by their relative difference.
_ABSOLUTE = frozenset(
    {
        "slip_outside_range_fraction",
        *SLIP_METRICS,
        "lateral_skid_max",
        "diverged_fraction",
        "ellipsoid_exit_fraction",
        "slip_clip_fraction",
    }
)


@dataclass(frozen=True)
class DesignCase:
    """One design of the study: the config's design with ``design.slip`` = ``slip``.

    Attributes
    ----------
    label : str
        ``design.slip [lo, hi]``.
    slip : (float, float)
        The design range [-].
    mu : float
        Its certified cost bound.
    slip_error_tolerated : float
        delta*: the slip-estimate error |i - i_hat| [-] for which E(P) stays certified invariant.
    initial_level : float
        e(0)' P e(0) of the config's initial error (<= 1: the runs start inside E(P), so
        ``ellipsoid_exit_fraction`` counts them).
    range_warning : str or None
        The line ``synth`` prints for this range (it excludes 0), else None.
    """

    label: str
    slip: tuple[float, float]
    mu: float
    slip_error_tolerated: float
    initial_level: float
    range_warning: str | None


@dataclass(frozen=True)
class Cell:
    """One compare of the study: a design, a plant, a terrain, every controller.

    Attributes
    ----------
    design : str
        The :attr:`DesignCase.label`.
    plant : str
        One of :data:`PLANTS`.
    terrain : str
        A key of :data:`TERRAINS`; ``""`` on the kinematic plant (no floor).
    values : dict of str to dict of str to float
        Controller -> metric of :data:`STUDY_METRICS` -> its mean (NaN: every run diverged,
        or no run started inside E(P); absent: the kinematic plant's slip is not measured).
    finished : dict of str to int
        Controller -> the runs that did not diverge.
    warnings : tuple of str
        ``compare``'s slip-clip warnings of this cell, one line each.
    elapsed_s : float
        Wall time of the cell [s].
    plant_line : str
        The ``plant:`` line of ``compare``'s tables for this cell (empty on the kinematic
        plant).
    """

    design: str
    plant: str
    terrain: str
    values: dict[str, dict[str, float]]
    finished: dict[str, int]
    warnings: tuple[str, ...]
    elapsed_s: float
    plant_line: str = ""


@dataclass(frozen=True)
class Agreement:
    """One metric of one controller on one terrain, on the traction and the MuJoCo plant.

    ``difference`` is ``traction - mujoco`` for a share or a skid speed, else ``(traction -
    mujoco) / mujoco`` for an error (relative; NaN where either is NaN, or MuJoCo's is 0 and
    traction's is not).
    """

    design: str
    terrain: str
    controller: str
    metric: str
    traction: float
    mujoco: float

    @property
    def relative(self) -> bool:
        """Whether :attr:`difference` is relative (an error [m]) or absolute (a share [-] or
        a skid speed [m/s])."""
        return self.metric not in _ABSOLUTE

    @property
    def difference(self) -> float:
        a, b = self.traction, self.mujoco
        if not (math.isfinite(a) and math.isfinite(b)):
            return float("nan")
        if not self.relative:
            return a - b
        if b == 0.0:
            return 0.0 if a == 0.0 else float("nan")
        return (a - b) / abs(b)


@dataclass(frozen=True, eq=False)
class PhysicsStudy:
    """What :meth:`StudyPlan.run` measured.

    Attributes
    ----------
    config : str
        The config's name; ``source`` where it was read from.
    runs, seed : int
        Monte Carlo runs per cell and their root seed (the same noise in every cell).
    designs : tuple of DesignCase
    terrains : tuple of Floor
    plants, controllers : tuple of str
    cells : tuple of Cell
        In the order designs x (kinematic, then each physical plant x terrain).
    left_out : dict of str to str
        Controllers not run, and why (``lmi_fixed`` without a certified unscheduled design),
        per design label: ``"label: controller"`` -> reason.
    patch_share : dict of str to float
        Terrain -> the share of the reference poses on its patches.
    elapsed_s : float
        Wall time of the study, syntheses included [s].
    command : str
        The command line that ran it (empty from the API).
    """

    config: str
    source: str
    runs: int
    seed: int
    designs: tuple[DesignCase, ...]
    terrains: tuple[Floor, ...]
    plants: tuple[str, ...]
    controllers: tuple[str, ...]
    cells: tuple[Cell, ...]
    left_out: dict[str, str]
    patch_share: dict[str, float]
    elapsed_s: float
    command: str = ""

    def cell(self, design: str, plant: str, terrain: str = "") -> Cell:
        """The cell of ``design`` (a label or its index), ``plant`` and ``terrain`` ("" on
        the kinematic plant); ``KeyError`` when the study did not run it."""
        label = self.designs[design].label if isinstance(design, int) else design
        for c in self.cells:
            if (c.design, c.plant, c.terrain) == (label, plant, terrain):
                return c
        raise KeyError((label, plant, terrain))

    def value(
        self, design: str | int, plant: str, terrain: str, controller: str, metric: str
    ) -> float:
        """One mean of the study (NaN where the cell has no such value)."""
        values = self.cell(design, plant, terrain).values.get(controller, {})
        return float(values.get(metric, float("nan")))

    @staticmethod
    def unit(metric: str) -> str:
        """The unit of one of :data:`STUDY_METRICS` (``-`` for a share)."""
        from slipbench.closedloop.metrics import METRICS, PHYSICS_METRICS

        return {**METRICS, **PHYSICS_METRICS, **SLIP_METRICS}[metric][0]

    def metrics(self) -> tuple[str, ...]:
        """The metrics of :data:`STUDY_METRICS` some cell has, in that order (the kinematic
        plant alone measures no slip and no skid)."""
        seen = {m for c in self.cells for v in c.values.values() for m in v}
        return tuple(m for m in STUDY_METRICS if m in seen)

    def ranking(self, cell: Cell, metric: str = "rms_e_y") -> tuple[str, ...]:
        """The controllers of ``cell`` from the smallest ``metric`` mean to the largest, those
        whose every run diverged last (in table order)."""
        finite = [(v[metric], n) for n, v in cell.values.items() if math.isfinite(v[metric])]
        rest = [n for n, v in cell.values.items() if not math.isfinite(v[metric])]
        return (*(n for _, n in sorted(finite)), *rest)

    def agreement(self) -> tuple[Agreement, ...]:
        """Traction against MuJoCo: every metric of :data:`AGREEMENT_METRICS`, per design,
        terrain and controller both plants ran (empty unless the study ran both)."""
        if not {"traction", "mujoco"} <= set(self.plants):
            return ()
        out = []
        for d in self.designs:
            for floor in self.terrains:
                tr = self.cell(d.label, "traction", floor.name)
                mj = self.cell(d.label, "mujoco", floor.name)
                for name in tr.values:
                    if name not in mj.values:
                        continue
                    for m in AGREEMENT_METRICS:
                        out.append(
                            Agreement(
                                d.label,
                                floor.name,
                                name,
                                m,
                                float(tr.values[name][m]),
                                float(mj.values[name][m]),
                            )
                        )
        return tuple(out)

    def warnings(self) -> tuple[str, ...]:
        """Every warning the study's commands would print: ``synth``'s range warning per
        design, then ``compare``'s slip-clip warnings per cell (prefixed with the cell)."""
        lines = [d.range_warning for d in self.designs if d.range_warning]
        for c in self.cells:
            where = f"{c.design}, {c.plant}" + (f" on {c.terrain}" if c.terrain else "")
            lines += [f"{where}: {w}" for w in c.warnings]
        return tuple(lines)

    def to_json(self) -> dict:
        """Plain data: provenance, designs, terrains, every cell's means and the agreement."""
        return {
            "config": self.config,
            "source": self.source,
            "runs": self.runs,
            "seed": self.seed,
            "command": self.command,
            "elapsed_s": self.elapsed_s,
            "plants": list(self.plants),
            "controllers": list(self.controllers),
            "metrics": list(STUDY_METRICS),
            "designs": [{**vars(d), "slip": list(d.slip)} for d in self.designs],
            "terrains": [
                {
                    "name": f.name,
                    "label": f.label,
                    "terrain": dict(f.terrain),
                    "patch_share": self.patch_share.get(f.name, 0.0),
                }
                for f in self.terrains
            ],
            "left_out": dict(self.left_out),
            "cells": [
                {
                    **{k: v for k, v in vars(c).items() if k != "warnings"},
                    "warnings": list(c.warnings),
                    "ranking_rms_e_y": list(self.ranking(c)),
                }
                for c in self.cells
            ],
            "agreement": [
                {**vars(a), "difference": a.difference, "relative": a.relative}
                for a in self.agreement()
            ],
            "warnings": list(self.warnings()),
        }

    def table(self, metric: str = "rms_e_y") -> str:
        """One Markdown table of ``metric`` per design (what ``slipbench physics`` prints)."""
        from slipbench.report.physics import metric_markdown

        return metric_markdown(self, metric)

    def _repr_markdown_(self) -> str:
        return self.table()

    def write(self, out_dir: Path | str) -> list[Path]:
        """Write ``physics.md``, ``physics.csv`` and ``physics.json`` into ``out_dir`` (each
        atomically); returns their paths."""
        from slipbench.report.physics import write_physics

        return write_physics(self, Path(out_dir))


def parse_names(value: Sequence[str] | str | None, known: Sequence[str], option: str):
    """The names of ``value`` (a comma-separated string or a sequence; None: every one of
    ``known``), each checked against ``known``, in the order given, without repeats.

    Raises
    ------
    UsageError
        For an unknown name (naming ``option``, the name and the known ones) or no name.
    """
    if value is None:
        return tuple(known)
    items = value.split(",") if isinstance(value, str) else list(value)
    names = []
    for item in items:
        name = str(item).strip()
        if not name:
            continue
        if name not in known:
            msg = f"{option}: unknown name {name!r}; expected some of {', '.join(known)}"
            raise UsageError(msg)
        if name not in names:
            names.append(name)
    if not names:
        msg = f"{option}: expected at least one of {', '.join(known)}, found none"
        raise UsageError(msg)
    return tuple(names)


def default_designs(config: Config) -> tuple[tuple[float, float], ...]:
    """The config's ``design.slip`` and, when it excludes 0, the range containing 0 checked
    for this design (:data:`~slipbench.experiments.slip_range.CHECKED`), if there is one."""
    from slipbench.experiments.slip_range import CHECKED

    own = tuple(float(x) for x in config.design.slip)
    if own[0] <= 0.0 <= own[1]:
        return (own,)
    return (own, *(c.slip for c in CHECKED if c.holds_for(config)))


def _slip_range(value) -> tuple[float, float]:
    """A design range from ``(lo, hi)`` or ``"lo,hi"`` (checked for meaning later, by the
    config)."""
    parts = value.split(",") if isinstance(value, str) else list(value)
    try:
        lo, hi = (float(p) for p in parts)
    except (TypeError, ValueError):
        msg = f"--design-slip: expected two numbers lo,hi (e.g. 0,0.25), found {value!r}"
        raise UsageError(msg) from None
    return lo, hi


def _label(slip: tuple[float, float]) -> str:
    return f"design.slip [{slip[0]:g}, {slip[1]:g}]"


def _cell_config(base: dict, slip, plant: str, floor: Floor | None, source: str) -> Config:
    """The config of one cell: ``base`` (a dumped config) with its design range, plant and
    terrain (the kinematic plant: no terrain; the MuJoCo settings only on its plant)."""
    data = {**base, "design": {**base["design"], "slip": list(slip)}}
    sim = {k: v for k, v in base.get("simulation", {}).items() if k not in ("terrain", "plant")}
    if plant != "mujoco":
        sim.pop("mujoco", None)
    sim["plant"] = plant
    if floor is not None:
        sim["terrain"] = dict(floor.terrain)
    data["simulation"] = sim
    return parse_config(data, source=source)


def slip_statistics(slip: np.ndarray, hi: float) -> dict[str, float]:
    """:data:`SLIP_METRICS` of measured slips ``slip`` (any shape; NaN after a run's stop is
    left out) for a design range whose upper edge is ``hi`` [-]; NaN when none is finite."""
    s = np.asarray(slip, dtype=float)
    s = s[np.isfinite(s)]
    if s.size == 0:
        return dict.fromkeys(SLIP_METRICS, float("nan"))
    return {
        "slip_abs_p99": float(np.percentile(np.abs(s), 99.0)),
        "slip_above_fraction": float(np.mean(s > hi)),
        "slip_braking_fraction": float(np.mean(s < BRAKING_SLIP)),
    }


def _values(res, hi: float) -> dict[str, dict[str, float]]:
    """Per controller: its study metrics, in :data:`STUDY_METRICS` order (the slip's
    statistics on a physical plant only)."""
    out = {}
    for name, table in res.summaries.items():
        tr = res.traces[name]
        extra = slip_statistics(tr.slip, hi) if tr.lateral_skid is not None else {}
        values = {**{m: float(table[m].mean) for m in table}, **extra}
        out[name] = {m: values[m] for m in STUDY_METRICS if m in values}
    return out


@dataclass(frozen=True, eq=False)
class StudyPlan:
    """A validated study, every cell prepared, nothing solved yet (:func:`plan_study`).

    Attributes
    ----------
    config : Config
        The config the cells derive from; ``source`` where it was read from.
    ranges : tuple of (float, float)
        The designs' ``design.slip`` [-].
    floors : tuple of Floor
    plants, controllers : tuple of str
    cells : tuple of (slip, plant, Floor or None, Prepared)
        In the study's order: designs x (kinematic, then each physical plant x terrain).
    mc : MonteCarlo
    command : str
    """

    config: Config
    source: str
    ranges: tuple[tuple[float, float], ...]
    floors: tuple[Floor, ...]
    plants: tuple[str, ...]
    controllers: tuple[str, ...]
    cells: tuple
    mc: MonteCarlo
    command: str = ""

    def run(self, log: Callable[[str], None] | None = None) -> PhysicsStudy:
        """Solve each design once (in memory) and run every cell; ``log(line)`` after each."""
        return _run(self, log or (lambda line: None))


def plan_study(
    config: Config,
    *,
    source: str = "",
    terrains: Sequence[str] | str | None = None,
    plants: Sequence[str] | str | None = None,
    controllers: Sequence[str] | str | None = None,
    designs: Sequence | None = None,
    mc: MonteCarlo | None = None,
    command: str = "",
) -> StudyPlan:
    """The study of ``config``, checked and prepared: every design x plant x terrain x
    controller, on the same runs (run it with :meth:`StudyPlan.run`).

    Parameters
    ----------
    config : Config
        The validated config: its robot, trajectory, noise and controllers.  A config with its
        own MuJoCo model file (``simulation.mujoco.model``) is refused: the terrains need the
        generated robot.
    terrains : str or sequence of str, optional
        Names of :data:`TERRAINS`, or ``"all"`` (default :data:`DEFAULT_TERRAINS`).
    plants : str or sequence of str, optional
        Names of :data:`PLANTS` (default: all).
    controllers : str or sequence of str, optional
        Default: the config's.
    designs : sequence of (lo, hi) or "lo,hi", optional
        The design ranges ``design.slip`` (default :func:`default_designs`).
    mc : MonteCarlo, optional
        Runs per cell and root seed (default: the config's).
    command : str
        The command line, recorded in the result.

    Raises
    ------
    UsageError, ConfigError, DesignRefused
        For a bad name, range or config (e.g. ``plants`` with ``mujoco`` without MuJoCo
        installed), before anything is solved.
    """
    from slipbench.experiments.prepare import prepare, resolve_controllers

    mc = MonteCarlo.of(config) if mc is None else mc
    if terrains is None:
        terrains = DEFAULT_TERRAINS
    elif terrains == "all" or (not isinstance(terrains, str) and list(terrains) == ["all"]):
        terrains = tuple(TERRAINS)
    floors = tuple(TERRAINS[n] for n in parse_names(terrains, tuple(TERRAINS), "--terrains"))
    kinds = parse_names(plants, PLANTS, "--plants")
    names = tuple(resolve_controllers(config, controllers))
    sim = config.simulation
    if sim.mujoco is not None and sim.mujoco.model is not None:
        msg = (
            "simulation.mujoco.model: the physics study drives the generated robot on its own "
            f"terrains; expected no model file, found {sim.mujoco.model}"
        )
        raise UsageError(msg)
    ranges = default_designs(config) if designs is None else tuple(map(_slip_range, designs))
    if not ranges:
        msg = "--design-slip: expected at least one range lo,hi, found none"
        raise UsageError(msg)
    ranges = tuple(dict.fromkeys(ranges))
    base = config.model_dump(mode="json")
    where = source or config.name
    cells = []
    for slip in ranges:
        for plant in kinds:
            for floor in (None,) if plant == "kinematic" else floors:
                cfg = _cell_config(base, slip, plant, floor, where)
                cells.append((slip, plant, floor, prepare(cfg, names, source=where)))
    physical = bool(set(kinds) - {"kinematic"})
    return StudyPlan(
        config, source, ranges, floors if physical else (), kinds, names, tuple(cells), mc, command
    )


def _design_case(slip, prep, gains) -> DesignCase:
    from slipbench.design.robust import slip_error_tolerated
    from slipbench.experiments.slip_range import range_warning

    e0 = np.asarray(prep.scenario.initial_error, dtype=float)
    return DesignCase(
        _label(slip),
        slip,
        float(gains.mu),
        float(slip_error_tolerated(prep.spec, gains.P, gains.gains)),
        float(e0 @ gains.P @ e0),
        range_warning(prep.config),
    )


def _run(plan: StudyPlan, log: Callable[[str], None]) -> PhysicsStudy:
    from slipbench.experiments.compare import simulate_compare
    from slipbench.experiments.obtain import solve
    from slipbench.experiments.prepare import prepare
    from slipbench.report.tables import plant_line

    start = time.monotonic()
    gains, cases, left_out, cells = {}, [], {}, []
    for slip in plan.ranges:
        prep = next(p for s, _, _, p in plan.cells if s == slip)
        gains[slip] = solve(prepare(prep.config, closed_loop=False), slip_analysis=False)
        cases.append(_design_case(slip, prep, gains[slip]))
        log(f"{_label(slip)}: mu {gains[slip].mu:.6g}")
    for slip, plant, floor, prep in plan.cells:
        t0 = time.monotonic()
        keep = Record(min(plan.mc.runs, TRACE_RUNS), bands=False)
        res = simulate_compare(prep, gains[slip], plan.mc, keep)
        for name, why in res.left_out.items():
            left_out[f"{_label(slip)}: {name}"] = why
        cell = Cell(
            _label(slip),
            plant,
            "" if floor is None else floor.name,
            _values(res, slip[1]),
            {n: int(t["rms_e_y"].runs) for n, t in res.summaries.items()},
            res.clip_warnings(),
            time.monotonic() - t0,
            plant_line(prep.scenario.physics) or "",
        )
        cells.append(cell)
        where = f" on {cell.terrain}" if cell.terrain else ""
        log(f"{cell.design}, {plant}{where}: {cell.elapsed_s:.1f} s")
    ref = plan.cells[0][3].scenario.ref_poses
    return PhysicsStudy(
        config=plan.config.name,
        source=plan.source,
        runs=plan.mc.runs,
        seed=plan.mc.seed,
        designs=tuple(cases),
        terrains=plan.floors,
        plants=plan.plants,
        controllers=tuple(n for n in plan.controllers if any(n in c.values for c in cells)),
        cells=tuple(cells),
        left_out=left_out,
        patch_share={f.name: f.patch_share(ref) for f in plan.floors},
        elapsed_s=time.monotonic() - start,
        command=plan.command,
    )


def physics(
    config: Config | Path | str,
    *,
    terrains: Sequence[str] | str | None = None,
    plants: Sequence[str] | str | None = None,
    controllers: Sequence[str] | str | None = None,
    designs: Sequence | None = None,
    runs: int | None = None,
    seed: int | None = None,
    mc: MonteCarlo | None = None,
    out: Path | str | None = None,
    log: Callable[[str], None] | None = None,
    command: str = "",
) -> PhysicsStudy:
    """The physics study: every design x plant x terrain x controller on the same runs.

    ``terrains`` are names of :data:`~slipbench.api.PHYSICS_TERRAINS`, or ``"all"`` (default
    :data:`~slipbench.api.PHYSICS_DEFAULT_TERRAINS`), and ``plants`` of
    :data:`~slipbench.api.PHYSICS_PLANTS` (default: all; ``mujoco`` needs
    ``pip install 'slipbench[physics]'``); ``controllers`` default to the config's;
    ``designs`` are ``design.slip`` ranges, ``(lo, hi)`` or ``"lo,hi"`` (default: the config's
    and, when it excludes 0, the range containing 0 checked for this design: ``[0, 0.25]`` for
    the paper's); ``mc`` (or ``runs``, ``seed``) as in :func:`compare`, per cell.  Each design
    is solved once, in memory.  Every argument and cell is checked before anything is solved
    or written; with ``out``, ``physics.md``, ``physics.csv`` and ``physics.json`` are written
    there, all or nothing.  ``log(line)`` after each synthesis and cell.

    Returns a :class:`PhysicsStudy`: ``.cells``, ``.value(design, plant, terrain, controller,
    metric)``, ``.ranking(cell)``, ``.agreement()`` (traction against MuJoCo), ``.warnings()``,
    ``.to_json()``, ``.write(out_dir)``; simulation estimates, not certified bounds.

    Examples
    --------
    >>> import slipbench.api as api
    >>> study = api.physics("configs/paper.yaml", terrains="dry", plants="traction",
    ...                     controllers="canudas", runs=1)  # doctest: +SKIP
    >>> [d.label for d in study.designs]  # doctest: +SKIP
    ['design.slip [0.1, 0.3]', 'design.slip [0, 0.25]']
    """
    from slipbench.io import staged_output

    source = str(config) if isinstance(config, str | Path) else ""
    cfg = load_config(config) if isinstance(config, str | Path) else config
    mc = pick(mc, partial(MonteCarlo.of, cfg), runs=runs, seed=seed)
    plan = plan_study(
        cfg,
        source=source,
        terrains=terrains,
        plants=plants,
        controllers=controllers,
        designs=designs,
        mc=mc,
        command=command,
    )
    if out is None:
        return plan.run(log)
    with staged_output(Path(out)) as stage:
        study = plan.run(log)
        study.write(stage)
    return study
