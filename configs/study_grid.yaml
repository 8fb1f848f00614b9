# The grid of `make study` (see configs/study.yaml and docs/guide/baselines.md, "The tuning study").
# R alone hardly moves the closed loop (the gains are pinned by the ellipsoid constraints
# (37)/(39)), so Psi and the state box are scaled too.
grid:
  design.R: [[0.1, 0.1], [1, 1], [10, 10], [100, 100]]
  design.performance_box: [[0.03, 0.03, 0.017], [0.075, 0.075, 0.0425], [0.15, 0.15, 0.085], [0.225, 0.225, 0.1275], [0.3, 0.3, 0.17], [0.375, 0.375, 0.2125], [0.45, 0.45, 0.255]]
  design.error_max: [[0.5, 0.5, 0.26], [1, 1, 0.52]]
