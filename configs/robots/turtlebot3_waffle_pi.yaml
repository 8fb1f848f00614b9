# slipbench config: ROBOTIS TurtleBot3 Waffle Pi.
# Source of the robot's numbers: ROBOTIS e-Manual, TurtleBot3 specifications: max translational
# velocity 0.26 m/s; wheel separation 0.287 m (turtlebot3_description); 20 Hz velocity loop.
# Units: m, s, rad, m/s; slip is dimensionless. Every key says what it means and, in
# parentheses, the paper's value. `slipbench synth` checks this design and, when it
# cannot be certified, says which key to change and to what.
name: turtlebot3_waffle_pi  # Experiment name; the artefact is artifacts/<name>.h5. (paper: paper)
robot:
  wheel_base: 0.287  # b: distance between the wheel centres [m]. (paper: 0.5)
  max_wheel_speed: 0.26  # v^M: largest linear wheel speed the actuators deliver [m/s] (Table 1). (paper: 2.5)
  min_wheel_speed: 0  # Lowest wheel speed the design may command [m/s] (>= 0); a certified bound only with design.input_bounds: both (the paper imposes none, footnote 1).
sample_time: 0.05  # T_m: controller sampling period [s]. (paper: 0.1)
design:
  wheel_speed_ref: [0.05, 0.15]  # [lo, hi] bounds of both reference wheel speeds v_r^ref, v_l^ref [m/s]. (paper: [0.4, 1.5])
  slip: [0, 0.15]  # [lo, hi] bounds of both slips i_r, i_l [-], lo <= hi < 1; lo < 0 covers braking (the ground faster than the rim). (paper: [0.1, 0.3])
  error_max: [0.3, 0.3, 0.5]  # State box (37): max |e_x| [m], |e_y| [m], |e_theta| [rad]. (paper: [1, 1, 0.52])
  performance_box: [0.05, 0.05, 0.15]  # Half-widths of the performance region Psi (39): e_x [m], e_y [m], e_theta [rad]. (paper: [0.3, 0.3, 0.17])
  Q: [1, 1, 0.1]  # State weight Q (3x3, PSD); a list of 3 numbers is its diagonal. (paper: [1, 1, 0.1])
  R: [1, 1]  # Input weight R (2x2, PD); a list of 2 numbers is its diagonal. (paper: [10, 10])
  model: paper  # paper: A_gamma of (14) with the paper's alpha_r; jacobian: the Jacobian of (7) at e=0, u=0, alpha = omega_ref.
  solver: clarabel  # Conic solver cvxpy hands problem (40) to.
  formulation: delta  # delta: (25) divided by T_m, in W = F S + G Y, with the decision variables scaled by error_max and (eta_bar, eta_bar/b) -- well conditioned at any T_m; shift: (25) as printed (ill-conditioned as T_m shrinks). Same feasible set and mu.
  input_bounds: upper  # upper: (35) bounds the wheel commands by v^M (the paper); both: also from below by robot.min_wheel_speed, LMIs of the form of (35) with the margin v_ref^lo/(1 - i^lo) - min_wheel_speed [m/s].
  slip_estimate_error: 0  # delta: bound on |i_w - i_hat_w| the design tolerates [-], 0 <= delta < slip hi - lo; 0 (the paper): exact slip; > 0: problem (40) robust to estimates off by up to delta.
  solver_options: {}  # Settings merged into every rung of the solver's settings ladder, these winning (names and types of the solver's own settings, e.g. clarabel max_iter: 200, tol_gap_rel: 1.0e-9; scs eps_abs: 1.0e-9).
trajectory:
  kind: sinusoid  # one of: paper, line, circle, figure_eight, sinusoid, csv, rosbag (paper: paper)
  duration: 20  # Length of the experiment [s]. (paper: 60)
  speed: 0.1  # Reference speed v_ref [m/s].
  omega_amplitude: 0.3  # Amplitude of omega_ref [rad/s].
  period: 10  # Period of omega_ref [s].
simulation:
  initial_error: [0.02, -0.02, 0.05]  # e(0) = [e_x, e_y, e_theta] [m, m, rad]. (paper: [0.2, -0.2, 0.1])
  slip:  # The true slip of the kinematic plant (the physical plants, simulation.plant: traction or mujoco, measure theirs and do not use it).
    kind: paper  # one of: paper, constant, sinusoid, random_walk (paper: paper)
    period_right: 17  # Period of i_r [s]. (paper: 17)
    period_left: 23  # Period of i_l [s]. (paper: 23)
  noise:
    position_std: 0.002  # Std of measured x and y [m]. (paper: 0.01)
    heading_std: 0.005  # Std of measured theta [rad]. (paper: 0.005)
    slip_std: 0.01  # Std of the slip estimate the controllers receive [-]. (paper: 0.01)
  runs: 20  # Monte Carlo runs for compare. (paper: 20)
  seed: 0  # Root seed, an integer in [0, 2^64) (the 64-bit Philox key). (paper: 0)
  engine: compiled  # compiled: the numba kernel (same arithmetic, run-parallel); numpy: the reference loop. Controllers the kernel cannot run use numpy.
  divergence_limit: 5  # A run whose error norm |e| exceeds this [m, rad] is stopped, diverged.
controllers:
  canudas:  # Canudas de Wit et al. [8], linear, no slip knowledge.
    zeta: 0.6  # Damping [-].
    beta: 1  # k2 = beta [1/m^2]: the turn-rate term is beta v_ref e_y [rad/s].
  slip_compensated:  # [8] with each wheel speed divided by (1 - slip estimate), after [13].
    zeta: 0.6  # Damping [-].
    beta: 1  # k2 = beta [1/m^2]: the turn-rate term is beta v_ref e_y [rad/s].
  adaptive: {}  # The paper's law (42)-(44), multilinear scheduling weights (certified inside Gamma).
