"""
Design for a TurtleBot3 and export C
====================================

Start from a robot preset (what ``slipbench init --robot turtlebot3_burger`` writes), synthesise
and certify its design, look at the gains and the certified ellipsoid, and export the law as C99
for the robot's control loop (what ``slipbench export --format c`` writes).
"""

# %%
# The presets and the config ``init`` writes
# ------------------------------------------
# Each preset holds the robot's published numbers (named in the header of the file; check them
# against your unit).  ``init_config`` returns the commented YAML; we write it into a temporary
# directory, as ``slipbench init --out`` would into your project.
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import slipbench as sb

for name, title in sb.presets().items():
    print(f"{name:22s} {title}")

init = sb.init_config("turtlebot3_burger")
print("\n".join(init.text.splitlines()[:12]))

tmp = tempfile.TemporaryDirectory()  # every file of this example goes here
work = Path(tmp.name)
config_path = work / "my_turtlebot.yaml"
config_path.write_text(init.text)

# %%
# Synthesise and certify
# ----------------------
# ``synthesize`` solves problem (40) and re-checks the answer with numpy, independently of the
# solver (the certificate).  The closed loop is not run here, so the engine does not matter; it
# is set to numpy as in the other examples.
cfg = sb.load_config(config_path, {"simulation.engine": "numpy"})
gains = sb.synthesize(cfg)
cert = gains.certificate
robot, design = cfg.robot, cfg.design
print(f"{cfg.name}: b = {robot.wheel_base} m, v^M = {robot.max_wheel_speed} m/s, ", end="")
print(f"T_m = {cfg.sample_time} s")
print(f"Gamma: v_ref in {design.wheel_speed_ref} m/s, slip in {design.slip}")
print(f"mu = {gains.mu:.6g} ({gains.solver}, {gains.status}); certificate passed: {cert.passed}")
print(f"  Lyapunov (21) at the vertices, rel.:  {cert.lyapunov_vertex_max_eig:.2e} (<= 1e-06)")
print(f"  largest spectral radius:            {cert.spectral_radius_max:.6f} (< 1)")
print(f"  input margin [m/s]:                 {cert.input_margin_min:.4f} (>= 0)")
print(f"  state margin [box fraction]:        {cert.state_margin_min:.4f} (>= 0)")
print(f"  max psi'P psi over Psi:             {cert.performance_max_level:.6f} (<= 1)")
print(f"E(P) stays invariant for slip-estimate errors up to {gains.slip_error_tolerated:.4f}")

# %%
# The deployed law
# ----------------
# ``gains.law()`` is the law the export carries, batched: error, reference wheel speeds and slip
# estimate in, wheel speeds out.  With no error it inverts the slip: ``v_ref / (1 - i)``.
law = gains.law()
v_ref = [[0.1, 0.12]]
print(law([[0.0, 0.0, 0.0]], v_ref, [[0.1, 0.1]]), "m/s at e = 0")
print(law([[0.05, -0.02, 0.1]], v_ref, [[0.1, 0.1]]), "m/s at e = (0.05 m, -0.02 m, 0.1 rad)")

# %%
# Export C99
# ----------
# The C law (header, source, Makefile, CMake and 1200 test vectors) is written only for a design
# whose certificate passed; the header's comment holds the provenance.
export = sb.export_law(gains, work / "export-c", "c")
print("wrote:", ", ".join(p.name for p in export.files))
header = export.out_dir / "slipbench_law.h"
print("\n".join(header.read_text().splitlines()[:30]))

# %%
# The gains and the ellipsoid
# ---------------------------
# Left: the 16 vertex gains K_j (u = K e, 2 x 3 each), one row per vertex of Gamma (reference
# wheel speeds and slips at their bounds); the law blends them with the multilinear weights of
# the current (v_ref, slip estimate).  Right: the cut e_theta = 0 of the invariant ellipsoid
# e'Pe <= 1 and of the performance box Psi it contains.
fig, (left, right) = plt.subplots(1, 2, figsize=(9, 4))
K = gains.gains.reshape(len(gains.vertices), 6)
image = left.imshow(K, aspect="auto", cmap="RdBu_r", vmin=-abs(K).max(), vmax=abs(K).max())
left.set_xticks(range(6), [f"K{r}{c}" for r in (1, 2) for c in ("x", "y", "th")])
left.set_ylabel("vertex j of Gamma")
left.set_title("vertex gains K_j")
fig.colorbar(image, ax=left)

angle = np.linspace(0, 2 * np.pi, 200)
circle = np.stack([np.cos(angle), np.sin(angle)])
ellipse = np.linalg.cholesky(np.linalg.inv(gains.P[:2, :2])) @ circle  # x'P2x = 1
psi = cfg.design.performance_box
right.plot(ellipse[0], ellipse[1], label="e'Pe = 1 (e_theta = 0)")
right.plot(
    [-psi[0], psi[0], psi[0], -psi[0], -psi[0]],
    [-psi[1], -psi[1], psi[1], psi[1], -psi[1]],
    label="Psi",
)
right.set_xlabel("e_x [m]")
right.set_ylabel("e_y [m]")
right.set_aspect("equal")
right.margins(0.05, 0.4)  # room for the legend
right.legend(loc="upper center", fontsize="small", ncols=2)
right.set_title(f"{cfg.name}: mu = {gains.mu:.4g}")
fig.tight_layout()
plt.show()

tmp.cleanup()
