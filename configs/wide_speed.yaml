# A wider reference-speed range (0.25 .. 1.75 m/s), affordable only with less slip (eta_bar > 0).
name: wide_speed
robot:
  wheel_base: 0.5            # b [m]
  max_wheel_speed: 2.5       # v^M [m/s]
sample_time: 0.1             # T_m [s]
design:
  wheel_speed_ref: [0.25, 1.75]      # [m/s]
  slip: [0.05, 0.20]                 # [-]  eta_bar = 2.5 - 1.75/0.8 = 0.3125 m/s
  error_max: [1.0, 1.0, 0.52]        # [m, m, rad]
  performance_box: [0.15, 0.15, 0.10] # [m, m, rad]
  Q: [1.0, 1.0, 0.1]
  R: [10.0, 10.0]
trajectory:
  kind: paper                # both reference wheel speeds sweep [0.25, 1.75] m/s
  duration: 40.0             # [s]
simulation:
  initial_error: [0.1, -0.1, 0.05]
  slip:
    kind: sinusoid
    mean: [0.12, 0.12]
    amplitude: [0.07, 0.06]
    period: [11.0, 17.0]     # [s]
  runs: 20
  seed: 2
