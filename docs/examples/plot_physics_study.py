"""
Against physics: the design range on a real floor
=================================================

The paper's model takes the slip as a given signal in ``[0.1, 0.3]``.  On a real floor the slip
comes from the tyres: about 0 where they grip, far beyond the range where they spin.  The
physics study runs the same controllers on the traction-limited plant and on a MuJoCo robot,
on named terrains, for the paper's design and for one whose range contains 0.  This example is
a small corner of it (20 s of the paper's path, two terrains, two runs); ``make physics`` runs
the whole matrix, and the user guide's physics verdict reads it.
"""

# %%
# A small study
# -------------
# Two designs (the config's ``[0.1, 0.3]`` and, because it excludes 0, the range
# ``[0, 0.25]`` checked for this design), two plants, dry concrete and wet grass.  The
# kinematic and traction cells run on the numpy engine, so that building these docs does not
# compile the numba kernel; the MuJoCo cells run MuJoCo's own loop.
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import slipbench as sb

try:
    ROOT = Path(__file__).resolve().parents[2]  # docs/examples/<this file>
except NameError:  # run cell by cell: the working directory is docs/examples
    ROOT = Path.cwd().resolve().parents[1]

cfg = sb.load_config(
    ROOT / "configs" / "paper.yaml",
    {"simulation.engine": "numpy", "trajectory.duration": 20.0},
)
terrains = ["dry", "wet_grass"]
plants = ["traction", "mujoco"]
controllers = ["canudas", "adaptive"]
study = sb.api.physics(cfg, terrains=terrains, plants=plants, controllers=controllers, runs=2)
print(study.table())

# %%
# The warnings
# ------------
# ``synth`` warns that the paper's range excludes 0, and ``compare`` that the adaptive law's
# estimate was clipped up to 0.1 on grip: it drives its wheels 11 % too fast.
for line in study.warnings():
    print("slipbench: warning:", line)

# %%
# Traction against MuJoCo
# -----------------------
# On these floors the wheels grip or creep, and the two plants agree: the relative difference
# of rms e_y, per design, terrain and controller.
for a in study.agreement():
    if a.metric == "rms_e_y":
        print(
            f"{a.design}, {a.terrain}, {a.controller}: traction {a.traction:.4f} m, "
            f"mujoco {a.mujoco:.4f} m ({100 * a.difference:+.1f} %)"
        )

# %%
# The figure
# ----------
# rms e_y per terrain: with the paper's range the adaptive law is the worst on grip (its
# estimate clipped up to 0.1); with a range containing 0 it is back beside the baseline.
fig, axes = plt.subplots(1, len(study.designs), figsize=(8, 3.6), sharey=True)
width = 0.8 / (len(plants) * len(controllers))
for ax, design in zip(axes, study.designs, strict=True):
    k = 0
    for plant in plants:
        for c in controllers:
            values = [study.value(design.label, plant, t, c, "rms_e_y") for t in terrains]
            x = np.arange(len(terrains)) + (k - 1.5) * width
            hatch = "//" if plant == "mujoco" else None
            ax.bar(
                x,
                values,
                width,
                label=f"{c}, {plant}",
                color=f"C{controllers.index(c)}",
                hatch=hatch,
                edgecolor="black",
                linewidth=0.5,
            )
            k += 1
    ax.set_xticks(np.arange(len(terrains)), terrains)
    ax.set_title(design.label)
axes[0].set_ylabel("mean rms e_y [m]")
axes[-1].legend(fontsize="small")
fig.tight_layout()
plt.show()
