"""
Scoring a ROS 2 bag
===================

Score a recorded run with the metrics of ``compare``.  A real robot's ``ros2 bag record`` is
the usual source; here the "robot" is one simulated run, written as a rosbag2 (MCAP) bag with
the API -- what ``slipbench compare --bag`` writes -- and then scored as any bag would be, with
the pose, reference, command and slip topics named.
"""

# %%
# A run to record
# ---------------
# One run of the paper's setup for two controllers.  The closed loop runs on the numpy engine,
# so that building these docs does not compile the numba kernel; the compiled kernel, the
# default, gives the same traces to within 1e-12.
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
from rosbags.highlevel import AnyReader

import slipbench as sb

try:
    ROOT = Path(__file__).resolve().parents[2]  # docs/examples/<this file>
except NameError:  # run cell by cell: the working directory is docs/examples
    ROOT = Path.cwd().resolve().parents[1]

cfg = sb.load_config(ROOT / "configs" / "paper.yaml", {"simulation.engine": "numpy"})
gains = sb.synthesize(cfg)
res = sb.compare(cfg, gains, runs=1, controllers=["slip_compensated", "adaptive"])

# %%
# Write the bag
# -------------
# ``write_bag`` writes a rosbag2 directory (``metadata.yaml`` and the ``.mcap``): per controller
# its odometry, wheel commands, slip and slip estimate and true error, the reference robot, /tf
# and the run's metadata.  Foxglove, PlotJuggler or ``ros2 bag play`` open it; no ROS
# installation is needed to write or read it.
tmp = tempfile.TemporaryDirectory()  # every file of this example goes here
bag = res.write_bag(Path(tmp.name) / "field_run.mcap")
size = sum(p.stat().st_size for p in bag.iterdir()) / 1e6
print(f"wrote {bag.name}/: {', '.join(sorted(p.name for p in bag.iterdir()))} ({size:.1f} MB)")

# %%
# Score it
# --------
# The topics map the roles of a log to the bag's topics; without ``reference`` the config's
# trajectory would be sampled at the log's times.  Metrics the bag cannot give are n/a, never 0:
# ``virtual_tv`` needs the virtual inputs, which the bag does not carry; ``slip_clip_fraction``
# cannot be counted from an estimate recorded after its clipping; ``step_time_us`` is a timing
# of the controller.
topics = {
    "pose": "/adaptive/odom",
    "reference": "/reference/odom",
    "cmd": "/adaptive/wheel_cmd",
    "slip": "/adaptive/slip",
    "slip_estimate": "/adaptive/slip_estimate",
}
scored = sb.score(bag, cfg, gains, topics=topics, label="field_run")
print(scored.table())
print("not available from this bag:", ", ".join(scored.missing))
for line in scored.warnings:
    print("warning:", line)

simulated = res.per_run["adaptive"]["rms_e_y"][0]
print(f"rms_e_y: {scored.values['rms_e_y']:.6f} m from the bag, {simulated:.6f} m as simulated")

# %%
# The recorded and the reference path
# -----------------------------------
# Read back with rosbags (the library slipbench reads and writes bags with): the two robots'
# odometry topics, in the bag's ``odom`` frame.
paths = {}
with AnyReader([bag]) as reader:
    for name in ["/reference/odom", "/adaptive/odom", "/slip_compensated/odom"]:
        conns = [c for c in reader.connections if c.topic == name]
        xy = []
        for conn, _, raw in reader.messages(connections=conns):
            pose = reader.deserialize(raw, conn.msgtype).pose.pose.position
            xy.append((pose.x, pose.y))
        paths[name] = list(zip(*xy, strict=True))

fig, (whole, start) = plt.subplots(1, 2, figsize=(9, 5.5))
for ax in (whole, start):
    ax.plot(*paths["/reference/odom"], "k--", lw=1, label="reference")
    ax.plot(*paths["/adaptive/odom"], label="adaptive (scored)")
    ax.plot(*paths["/slip_compensated/odom"], alpha=0.7, label="slip_compensated")
    ax.set_xlabel("x [m]")
    ax.set_aspect("equal")
whole.set_ylabel("y [m]")
whole.set_title("the 60 s run")
start.set_xlim(-0.3, 2.2)
start.set_ylim(-2.2, 0.3)
start.set_title("the first metres: e(0) = (0.2, -0.2, 0.1)")
start.legend(loc="upper right")
fig.suptitle(f"field_run: rms_e_y {scored.values['rms_e_y']:.4f} m (adaptive, from the bag)")
fig.tight_layout()
plt.show()

tmp.cleanup()
