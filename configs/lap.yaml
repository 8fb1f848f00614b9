# A recorded reference (configs/recorded/lap.csv) on the paper's robot and design.
name: lap
robot:
  wheel_base: 0.5            # b [m]
  max_wheel_speed: 2.5       # v^M [m/s]
sample_time: 0.1             # T_m [s]
design:
  wheel_speed_ref: [0.4, 1.5]        # v_r^ref, v_l^ref in [0.4, 1.5] m/s
  slip: [0.10, 0.30]                 # i_r, i_l in [10, 30] %
  error_max: [1.0, 1.0, 0.52]        # |e_x|, |e_y| [m], |e_theta| [rad]
  performance_box: [0.3, 0.3, 0.17]  # Psi half-widths [m, m, rad]
  Q: [1.0, 1.0, 0.1]                 # Q = diag(1, 1, 0.1)
  R: [10.0, 10.0]                    # R = 10 I_2
  model: paper
  solver: clarabel
trajectory:
  kind: csv
  path: recorded/lap.csv   # relative to this file; the duration is the file's
simulation:
  initial_error: [0.2, -0.2, 0.1]   # e(0) [m, m, rad]
  slip:
    kind: paper              # both true slips sweep [0.10, 0.30]
    period_right: 17.0       # [s]
    period_left: 23.0        # [s]
  noise:
    position_std: 0.01       # [m] on measured x, y
    heading_std: 0.005       # [rad] on measured theta
    slip_std: 0.01           # [-] on the slip estimate
  runs: 20
  seed: 0
controllers:
  canudas: {zeta: 0.6, beta: 1.0}
  canudas_nonlinear: {zeta: 0.6, beta: 1.0}
  slip_compensated: {zeta: 0.6, beta: 1.0}
  ltv_unicycle: {q_tolerance: [0.0625, 0.125, 2.0], r_effort: [1.0, 2.0]}   # WPILib defaults
  ltv_slip_compensated: {q_tolerance: [0.0625, 0.125, 2.0], r_effort: [1.0, 2.0]}
  adaptive: {}
