# The PID baseline against the adaptive fuzzy controller on the paper's circle
# scenario (x(0) = [1 0], T_L = 10): a sweep over the whole controller section,
# one case per controller, one metrics table (results/pid_vs_fuzzy/sweep.csv).
# The fuzzy case uses the gains as exchanged, the reading nearest the paper.
name: pid_vs_fuzzy
description: "paper_circle with PID and with the adaptive fuzzy controller"
duration: 10.0
step: 2.0e-4
stage:
  integrator: rk4
  max_internal_step: 1.0e-4
  position_start: 1.0
  velocity_start: 0.0
contour: {kind: circle, radius: 1, angular_speed: 1}
disturbances:
  x: {kind: constant, value: 10}
  y: {kind: constant, value: 10}
sweep:
  controller:
    - {kind: adaptive_fuzzy, k1: 10, k2: 1, r: 50, q11: 50, q12: 0, q22: 50}
    - {kind: pid, kp: 100, ki: 500, kd: 4}
