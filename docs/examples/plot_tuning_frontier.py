"""
The tuning frontier: does a certified design beat [13]?
=======================================================

On the paper's setup the slip-compensated law [13] has a smaller lateral error than the
paper's own design.  Sweep a small grid of designs -- the weight R and the performance box Psi
-- synthesise and certify each, run the closed loop on every certified one, and plot lateral
error against smoothness: the tuning frontier of ``make study`` (56 designs there, 6 here).
"""

# %%
# The grid
# --------
# ``parse_grid`` takes the ``--grid`` strings of the command line or a mapping of key to values;
# the sweep runs the cartesian product.  ``configs/study.yaml`` is the paper's setup with the
# study's controllers.  The closed loop runs on the numpy engine, so that building these docs does
# not compile the numba kernel; the compiled kernel, the default, gives the same traces to within
# 1e-12.
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

import slipbench as sb

try:
    ROOT = Path(__file__).resolve().parents[2]  # docs/examples/<this file>
except NameError:  # run cell by cell: the working directory is docs/examples
    ROOT = Path.cwd().resolve().parents[1]

grid = sb.parse_grid(
    {
        "design.performance_box": [[0.075, 0.075, 0.0425], [0.15, 0.15, 0.085], [0.3, 0.3, 0.17]],
        "design.R": [[1, 1], [10, 10]],
    }
)
for axis in grid:
    print(axis.key, axis.values)

# %%
# The sweep
# ---------
# Serially in this process (``scheduler="none"``; the default is a local Dask cluster), 10 runs
# per certified design, the per-point cache in a temporary directory.  ``make study`` also runs
# the unscheduled design ``lmi_fixed`` and the LTV baselines; they are left out here for time.
with tempfile.TemporaryDirectory() as cache:
    res = sb.sweep(
        ROOT / "configs" / "study.yaml",
        grid,
        compare=True,
        runs=10,
        controllers=["slip_compensated", "adaptive"],
        scheduler="none",
        cache=cache,
        overrides={"simulation.engine": "numpy"},
    )

print(f"{'design':64s} {'status':10s} {'mu':>8s} {'rms_e_y':>8s} {'virtual_tv':>10s}")
for label, point in zip(res.labels(), res.results, strict=True):
    a = point.metrics.get("adaptive", {})  # empty where the design did not certify
    mu = float("nan") if point.mu is None else point.mu
    print(
        f"{label:64s} {point.status.value:10s} {mu:8.4g} "
        f"{a.get('rms_e_y', float('nan')):8.5f} {a.get('virtual_tv', float('nan')):10.2f}"
    )

# %%
# The verdict
# -----------
# Does a certified design beat [13] on lateral error at equal or better smoothness?  The same
# verdict ``make study`` writes to ``verdict.md``.
for v in res.verdicts:
    print(f"{v.competitor}: rms_e_y {v.competitor_y:.5f} m at virtual_tv {v.competitor_x:.2f}")
    if v.beats:
        print(f"  beaten by {v.best[1]} at [{v.best[0]}]: {v.best_y:.5f} m, {v.best_x:.2f}")
        print(f"  the smoothest that beats it: {v.smoothest[1]} at [{v.smoothest[0]}]")
    else:
        print("  not beaten by any certified design of this grid")

# %%
# The caveat, plainly: the designs with a small Psi do not cover the paper's initial error
# e(0) = (0.2, -0.2, 0.1), which lies outside their Psi and their ellipsoid, so their mu bounds
# nothing about these runs; what is certified is the law, not this transient.
#
# The frontier
# ------------
# One dot per certified design (x: total variation of the virtual inputs, y: lateral RMS
# error), their Pareto front, and [13] as a star (it does not depend on the design).  Left and
# down is better.
fig, ax = plt.subplots(figsize=(7, 4.5))
pts = sorted(
    (p.metrics["adaptive"]["virtual_tv"], p.metrics["adaptive"]["rms_e_y"])
    for p in res.results
    if "adaptive" in p.metrics
)
ax.scatter(*zip(*pts, strict=True), label="adaptive, one certified design each")
front, best = [], float("inf")
for x, y in pts:  # sorted by smoothness: keep each new best error
    if y < best:
        front.append((x, y))
        best = y
ax.plot(*zip(*front, strict=True), "--", alpha=0.6, label="Pareto front")
base = next(p.metrics["slip_compensated"] for p in res.results if p.metrics)
ax.scatter(base["virtual_tv"], base["rms_e_y"], marker="*", s=250, c="k", label="[13]")
ax.set_xlabel("virtual_tv [-]")
ax.set_ylabel("rms_e_y [m]")
ax.set_title(f"study config: {len(res.results)} designs, 10 runs each")
ax.legend()
fig.tight_layout()
plt.show()
