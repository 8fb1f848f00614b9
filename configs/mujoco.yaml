# The paper's robot, reference and noise on the MuJoCo plant (pip install 'slipbench[physics]'):
# a rigid-body robot generated from the robot section (r 0.1 m, 20.2 kg, 5.9 N m per wheel: the
# derived defaults of b 0.5 m) on a dry floor, its slip made by contact friction and measured
# (docs/guide/physics.md).  The design's slip range contains 0 (the slip a dry floor makes);
# the paper's [0.10, 0.30] excludes it, so every slip estimate would be clipped up to 0.1.
name: mujoco
robot:
  wheel_base: 0.5            # b [m]
  max_wheel_speed: 2.5       # v^M [m/s]
sample_time: 0.1             # T_m [s]
design:
  wheel_speed_ref: [0.4, 1.5]        # [m/s]
  slip: [0.0, 0.25]                  # [-]: contains 0 ([0, 0.3] does not certify)
  error_max: [1.0, 1.0, 0.52]        # [m, m, rad]
  performance_box: [0.3, 0.3, 0.17]  # [m, m, rad]
  Q: [1.0, 1.0, 0.1]
  R: [10.0, 10.0]
  model: paper
  solver: clarabel
trajectory:
  kind: paper
  duration: 60.0             # [s]
  period_right: 20.0         # [s]
  period_left: 13.0          # [s]
simulation:
  initial_error: [0.2, -0.2, 0.1]   # e(0) [m, m, rad]
  noise:
    position_std: 0.01       # [m]
    heading_std: 0.005       # [rad]
    slip_std: 0.01           # [-] on the measured slip
  plant: mujoco
  terrain:
    friction: 1.0            # mu: dry concrete
  runs: 20
  seed: 0
controllers:
  canudas: {zeta: 0.6, beta: 1.0}
  canudas_nonlinear: {zeta: 0.6, beta: 1.0}
  slip_compensated: {zeta: 0.6, beta: 1.0}
  ltv_unicycle: {q_tolerance: [0.0625, 0.125, 2.0], r_effort: [1.0, 2.0]}
  ltv_slip_compensated: {q_tolerance: [0.0625, 0.125, 2.0], r_effort: [1.0, 2.0]}
  adaptive: {}
  lmi_fixed: {}
  adaptive_lp: {}
