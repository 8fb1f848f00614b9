"""
Reproduce the paper's comparison
================================

Synthesise the paper's design (problem (40) on ``configs/paper.yaml``), run the same noisy Monte
Carlo runs for every controller, print the metrics table, check the paper's three claims against
it, and draw the tracking errors over time -- what ``slipbench synth`` and ``slipbench compare``
do on the command line.
"""

# %%
# The config and the design
# -------------------------
# ``load_config`` takes ``--set``-style overrides.  The closed loop runs on the numpy engine
# (``simulation.engine: numpy``) so that building these docs does not compile the numba kernel;
# the compiled kernel, the default, gives the same traces to within 1e-12.
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import slipbench as sb

try:
    ROOT = Path(__file__).resolve().parents[2]  # docs/examples/<this file>
except NameError:  # run cell by cell: the working directory is docs/examples
    ROOT = Path.cwd().resolve().parents[1]

cfg = sb.load_config(ROOT / "configs" / "paper.yaml", {"simulation.engine": "numpy"})
gains = sb.synthesize(cfg)  # solved and certified in memory: nothing is written
cert = gains.certificate
print(f"mu = {gains.mu:.6g}, certificate passed: {cert.passed}")
print(f"largest spectral radius over Gamma: {cert.spectral_radius_max:.4f}")
print(f"input margin {cert.input_margin_min:.4f} m/s, state margin {cert.state_margin_min:.4f}")

# %%
# The Monte Carlo comparison
# --------------------------
# Every controller of the config sees the same 20 noisy runs (the paper's 60 s trajectory and
# slip).  ``lmi_fixed`` (one gain for all vertices) is left out: on the paper's Gamma the
# unscheduled problem (40) has no solution.  The cells are means with the 95 % t-interval over
# the runs: simulation estimates, not certified bounds.
res = sb.compare(cfg, gains, runs=20)
print("left out:", res.left_out)
print(res.table())

# %%
# The paper's claims, checked on these numbers
# --------------------------------------------
mean = {(r.controller, r.metric): r.mean for r in res.metrics}
aware = ["slip_compensated", "ltv_slip_compensated", "adaptive", "adaptive_lp"]
ratio = min(mean["canudas", "rms_e_y"] / mean[c, "rms_e_y"] for c in aware)
print(f"slip-aware laws beat [8]: rms_e_y at least {ratio:.1f} x smaller")
best = min(res.summaries, key=lambda c: mean[c, "rms_e_y"])
print(
    f"smallest rms_e_y: {best} ({mean[best, 'rms_e_y']:.4f} m) vs adaptive "
    f"({mean['adaptive', 'rms_e_y']:.4f} m): "
    + ("reproduced" if best.startswith("adaptive") else "not reproduced")
)
smooth = min(res.summaries, key=lambda c: mean[c, "virtual_tv"])
print(
    f"smoothest virtual inputs: {smooth} (virtual_tv {mean[smooth, 'virtual_tv']:.2f} vs "
    f"{mean['slip_compensated', 'virtual_tv']:.2f} for [13], "
    f"{mean['canudas', 'virtual_tv']:.2f} for [8])"
)

# %%
# The errors over time
# --------------------
# The true tracking error (reference vs true pose) of three laws: the median over the runs and
# the 5-95 % band.  [8] does not know the slip and keeps a large error; [13] and the adaptive
# law remove the initial error, [13] faster.
fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
for name in ["canudas", "slip_compensated", "adaptive"]:
    tr = res.traces[name]
    for k, ax in enumerate(axes):
        lo, mid, hi = np.percentile(tr.e_true[:, :, k], [5, 50, 95], axis=1)
        ax.plot(tr.t, mid, label=name)
        ax.fill_between(tr.t, lo, hi, alpha=0.25)
axes[0].set_ylabel("e_x [m]")
axes[1].set_ylabel("e_y [m]")
axes[1].set_xlabel("t [s]")
axes[0].legend(loc="upper right")
axes[0].set_title(f"paper config, {res.runs} runs: median and 5-95 % band")
fig.tight_layout()
plt.show()
