"""
Margins of a robot with delay
=============================

The certificate covers the ideal plant only.  A real robot applies its command a sample or more
late, its motors lag, its driver ramps.  How much input delay does each controller survive?
Run the closed loop with one sample of delay, then let ``margins`` find each controller's delay
margin (the largest delay at which no run diverges and the lateral error stays within twice the
controller's own ideal-plant value).
"""

# %%
# The design, and one sample of delay
# -----------------------------------
# The paper's robot with a 20 s trajectory (instead of 60 s) to keep this example short.  The
# plant keys (``robot.input_delay`` here) are no input of the design, so one design serves every
# plant.  The closed loop runs on the numpy engine, so that building these docs does not compile
# the numba kernel; the compiled kernel, the default, gives the same traces to within 1e-12.
from pathlib import Path

import matplotlib.pyplot as plt

import slipbench as sb

try:
    ROOT = Path(__file__).resolve().parents[2]  # docs/examples/<this file>
except NameError:  # run cell by cell: the working directory is docs/examples
    ROOT = Path.cwd().resolve().parents[1]

config = ROOT / "configs" / "paper.yaml"
short = {"simulation.engine": "numpy", "trajectory.duration": 20.0}
cfg = sb.load_config(config, short)
gains = sb.synthesize(cfg)
controllers = ["canudas", "slip_compensated", "adaptive"]

for delay in [0, 1]:
    plant = sb.load_config(config, {**short, "robot.input_delay": delay})
    res = sb.compare(plant, gains, runs=10, controllers=controllers)
    rms = {r.controller: r.mean for r in res.metrics if r.metric == "rms_e_y"}
    print(f"input delay {delay} sample(s): rms_e_y", {c: round(v, 5) for c, v in rms.items()})

# %%
# The delay margins
# -----------------
# A coarse scan of the delay (0, 1, 2, 3, 5, 8, ... samples), then bisection between the last
# passing and the first failing value, every evaluation on the same noise (10 runs).  The
# margin table is what ``slipbench margins`` prints.  The short run weighs the initial transient
# more than the full 60 s does, so these margins are not the user guide's 60 s numbers.
margins = sb.margins(cfg, gains, controllers=controllers, runs=10, axes=["delay"])
print(margins.table())
for c in controllers:
    m = margins.margin(c, "delay")
    first = "none scanned" if m.first_fail is None else f"{m.first_fail:g}"
    print(f"{c}: delay margin {m.margin:g} samples (first failing: {first}), ", end="")
    print(f"ideal rms_e_y {m.ideal:.4f} m, limit {m.limit:.4f} m")
print(f"{len(margins.evaluations)} evaluations in {margins.elapsed_s:.1f} s")

# %%
# The scan
# --------
# The criterion metric against the delay, one curve per controller: filled points pass, hollow
# ones fail (the error limit or a diverged run); the dotted line is each controller's limit.
# [8] "tolerates" more delay mostly because its ideal error is already large: the criterion is
# relative, "how much worse than itself".
fig, ax = plt.subplots(figsize=(7, 4.2))
for k, c in enumerate(controllers):
    ev = sorted((e.value, e.metric, e.passed) for e in margins.evaluations if e.controller == c)
    color = f"C{k}"
    ax.plot([v for v, _, _ in ev], [m for _, m, _ in ev], color=color, label=c)
    for v, m, passed in ev:
        ax.plot(v, m, "o", color=color, mfc=color if passed else "none")
    ax.axhline(margins.margin(c, "delay").limit, color=color, ls=":", lw=1)
ax.set_xscale("symlog", linthresh=1)
scanned = sorted({e.value for e in margins.evaluations})
ax.set_xticks(scanned, [f"{v:g}" for v in scanned])
ax.set_xlim(-0.3, max(scanned) * 1.15)
ax.set_yscale("log")
ax.set_xlabel("input delay d [samples of 0.1 s]")
ax.set_ylabel("mean rms_e_y [m]")
ax.set_title("delay margins (criterion rms_e_y <= 2x the ideal plant's)")
ax.legend()
fig.tight_layout()
plt.show()
