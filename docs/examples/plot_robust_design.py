"""
A robust design under slip-estimation error
===========================================

The certificate assumes the law knows the slip; on a robot it gets an estimate.  How large an
estimate error does the paper's design tolerate, and what does a design made for a bounded
error, ``design.slip_estimate_error``, cost in mu and change in the closed loop?
"""

# %%
# What the nominal design tolerates
# ---------------------------------
# ``gains.slip_error_tolerated`` is delta*: the largest bound ``|i - i_hat| <= delta`` per wheel
# for which the invariant ellipsoid E(P) stays certified invariant.  ``gains.analyse`` gives, at
# one delta, whether E(P) is invariant and the ultimate level r^2 the error converges into.
# The closed loop below runs on the numpy engine, so that building these docs does not compile
# the numba kernel; the compiled kernel, the default, gives the same traces to within 1e-12.
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import slipbench as sb
import slipbench.api

try:
    ROOT = Path(__file__).resolve().parents[2]  # docs/examples/<this file>
except NameError:  # run cell by cell: the working directory is docs/examples
    ROOT = Path.cwd().resolve().parents[1]

config = ROOT / "configs" / "paper.yaml"
numpy_engine = {"simulation.engine": "numpy"}
nominal = sb.synthesize(sb.load_config(config, numpy_engine))
delta_star = nominal.slip_error_tolerated
print(f"nominal design: mu = {nominal.mu:.6g}, delta* = {delta_star:.5f}")
print("a guarantee", sb.api.SLIP_ERROR_SCOPE)

deltas = [0.004, 0.008, 0.012, 0.016]
levels = []
for delta in deltas:
    a = nominal.analyse(slip_error=delta)
    levels.append(a.ultimate_level)
    print(
        f"delta = {delta:.3f}: E(P) invariant {a.invariant!s:5s}  r^2 = {a.ultimate_level:.4g}  "
        f"mu' = {a.mu_homogeneous:.4g}"
    )

# %%
# A design made for a bounded error of 0.01
# -----------------------------------------
# With ``design.slip_estimate_error: 0.01`` problem (40) holds on a cover of every true slip
# and estimate within 0.01 of each other (``|i - i_hat| <= 0.01``), with the constant term of
# the error dynamics.  A sweep over that key solves the scheduled design at each value and runs
# the closed loop on it.  ``synthesize`` would also solve the robust unscheduled design and
# compute the robust design's own delta* (measured on two shared cores: 68 s, against 26 s for
# this sweep point).  Both designs run ``adaptive`` on the same 10 runs of the paper's Gaussian
# estimate noise (sigma = 0.01: one sigma, not a bound).
with tempfile.TemporaryDirectory() as cache:
    res = sb.sweep(
        config,
        {"design.slip_estimate_error": [0.0, 0.01]},
        compare=True,
        runs=10,
        controllers=["adaptive"],
        scheduler="none",
        cache=cache,
        overrides=numpy_engine,
    )
for label, point in zip(res.labels(), res.results, strict=True):
    m = point.metrics["adaptive"]
    print(
        f"{label}: {point.status.value}, mu = {point.mu:.6g}; adaptive rms_e_y "
        f"{m['rms_e_y']:.5f} m, virtual_tv {m['virtual_tv']:.2f}, "
        f"left E(P) in {m['ellipsoid_exit_fraction']:.0%} of the runs"
    )
mu_nominal, mu_robust = (p.mu for p in res.results)
print(f"the certificate for delta = 0.01 costs {mu_robust / mu_nominal - 1:+.0%} in mu")

# %%
# The picture
# -----------
# Left: the nominal design's ultimate level r^2 against the error bound delta; past delta*
# E(P) is no longer certified invariant (r^2 infinite, not drawn).  Right: mu of the nominal
# and of the robust design.
fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.8))
finite = np.isfinite(levels)
left.plot(np.array(deltas)[finite], np.array(levels)[finite], "o-", label="nominal design")
left.axvline(delta_star, color="k", ls="--", label=f"delta* = {delta_star:.4f}")
left.axhline(1.0, color="gray", ls=":", label="boundary of E(P)")
left.set_xlabel("bound on |i - i_hat| per wheel, delta [-]")
left.set_ylabel("ultimate level r^2 [-]")
left.legend(fontsize="small")
right.bar(["nominal", "robust, delta = 0.01"], [mu_nominal, mu_robust], color=["C0", "C1"])
right.set_ylabel("certified cost bound mu")
fig.tight_layout()
plt.show()
