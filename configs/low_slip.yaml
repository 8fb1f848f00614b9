# Firm ground: slip below 10 %; a figure-eight under a random-walk slip.
name: low_slip
robot:
  wheel_base: 0.5            # b [m]
  max_wheel_speed: 2.5       # v^M [m/s]
sample_time: 0.1             # T_m [s]
design:
  wheel_speed_ref: [0.4, 1.5]        # [m/s]
  slip: [0.0, 0.10]                  # [-]
  error_max: [1.0, 1.0, 0.52]        # [m, m, rad]
  performance_box: [0.3, 0.3, 0.17]  # [m, m, rad]
  Q: [1.0, 1.0, 0.1]
  R: [10.0, 10.0]
trajectory:
  kind: figure_eight
  duration: 40.0             # [s]
  speed: 0.9                 # [m/s]
  radius: 1.5                # [m]
simulation:
  initial_error: [0.1, 0.1, -0.05]
  slip:
    kind: random_walk
    start: [0.05, 0.05]
    step_std: 0.02           # [1/sqrt(s)]
  runs: 20
  seed: 1
