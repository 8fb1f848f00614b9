"""
Slip from the robot's own sensors
=================================

The controllers' slip estimate is, by default, an oracle: the true slip plus a little noise.
A robot has encoders, a gyro and a ground-speed source instead.  Run the adaptive law with the
``ekf`` and ``interval`` estimators of ``simulation.estimator``, see how far their estimates
are from the true slip, and in how many samples their bound delta(k) stays within the delta*
the design tolerates: the share of samples in which the certificate's assumption held.
"""

# %%
# The design and three estimators
# -------------------------------
# The paper's robot on a 20 s trajectory (instead of 60 s) to keep this example short, on the
# numpy engine (no kernel compile for a short example; the kernel gives the same to 1e-12).
# The sensors are the defaults of ``simulation.sensors``: 2048-count encoders, a 100 Hz gyro
# (0.002 rad/s noise, bounded at 0.006), a 10 Hz speed source (0.02 m/s, bounded at 0.05).
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import slipbench as sb

try:
    ROOT = Path(__file__).resolve().parents[2]  # docs/examples/<this file>
except NameError:  # run cell by cell: the working directory is docs/examples
    ROOT = Path.cwd().resolve().parents[1]

config = ROOT / "configs" / "paper.yaml"
short = {"simulation.engine": "numpy", "trajectory.duration": 20.0}
gains = sb.synthesize(sb.load_config(config, short))
print(f"delta* of the paper design: {gains.slip_error_tolerated:.5f}")

#: Better sensors and a slip rate matched to the paper's slip (at most 0.037 /s): RTK-grade
#: ground speed, a calibrated gyro, 8192-count encoders.
PRECISE = {
    "simulation.sensors.encoders.counts_per_revolution": 8192,
    "simulation.sensors.gyro.noise_std": 0.0005,
    "simulation.sensors.gyro.noise_bound": 0.0015,
    "simulation.sensors.speed_source.noise_std": 0.002,
    "simulation.sensors.speed_source.noise_bound": 0.005,
    "simulation.estimator_options.slip_rate": 0.05,
    "simulation.estimator_options.slip_rate_std": 0.01,
}
cases = {
    "oracle": {},
    "ekf": {"simulation.estimator": "ekf"},
    "interval": {"simulation.estimator": "interval"},
    "interval, precise": {"simulation.estimator": "interval", **PRECISE},
}
results = {}
for label, items in cases.items():
    cfg = sb.load_config(config, {**short, **items})
    results[label] = sb.compare(cfg, gains, runs=4, controllers=["adaptive"])

# %%
# The numbers
# -----------
# ``slip_error_rms`` is the error of the estimate the law got (after the clip into
# ``design.slip``); ``slip_bound_mean`` the estimator's bound; the share is
# ``slip_bound_within_tolerance_fraction``.  The interval's bound is guaranteed (under its
# sensors' error bounds and slip rate), the EKF's is 3 sigma, not guaranteed.
names = ["rms_e_y", "slip_error_rms", "slip_bound_mean", "slip_bound_within_tolerance_fraction"]
for label, res in results.items():
    row = {r.metric: r.mean for r in res.metrics if r.metric in names}
    cells = ", ".join(f"{k} {row[k]:.4g}" for k in names if k in row)
    print(f"{label:18s} {cells}")
    advice = res.bound_advice()
    if advice is not None:
        print(f"{'':18s} {advice.line()}")

# %%
# The estimate and its bound
# --------------------------
# Run 0 of the adaptive law, right wheel: the true slip, each estimate, and the interval
# estimator's band estimate +- delta(k).  The certificate holds where the band's half-width is
# below delta* (dotted, around the true slip).
fig, ax = plt.subplots(figsize=(7, 4.2))
tr = results["oracle"].traces["adaptive"]
t = tr.t[:-1]
ax.plot(t, tr.slip[:, 0, 0], color="k", lw=2, label="true slip i_r")
for k, label in enumerate(["ekf", "interval, precise"]):
    tr = results[label].traces["adaptive"]
    est, bound = tr.slip_est[:, 0, 0], tr.slip_bound[:, 0, 0]
    ax.plot(t, est, color=f"C{k}", label=f"{label} estimate")
    ax.fill_between(t, est - bound, est + bound, color=f"C{k}", alpha=0.2, lw=0)
delta = gains.slip_error_tolerated
true = results["oracle"].traces["adaptive"].slip[:, 0, 0]
ax.plot(t, true - delta, "k:", lw=1, label="true slip +- delta*")
ax.plot(t, true + delta, "k:", lw=1)
ax.set_ylim(np.nanmin(true) - 0.1, np.nanmax(true) + 0.1)
ax.set_xlabel("t [s]")
ax.set_ylabel("slip [-]")
ax.set_title("slip estimates of the adaptive law, with their bound delta(k)")
ax.legend(loc="upper right", fontsize=8)
fig.tight_layout()
plt.show()
