# Error-controlled communication step: each step of h is checked against two
# of h/2 (rolled back through fmi2GetFMUstate/fmi2SetFMUstate), and the step
# grows or shrinks to keep the scaled difference within rtol/atol.
# Otherwise paper_circle.  Every accepted and rejected step is in steps.csv.
# - Measured on 2 s: 3336 accepted and 23 rejected steps, 1.5e-4 rad from the
#   monolithic reference; fixed steps need 5e-5 s (40 000 steps) for that
#   (README, "Error-controlled steps").
name: circle_error_controlled
description: "paper_circle with an error-controlled communication step (step doubling with rollback)"
duration: 10.0
step: 2.0e-4                  # not used for stepping: step_control decides; the output grid of --monolithic
coupling: gauss-seidel
step_control:
  rtol: 1e-3
  atol: 1e-3
  min_step: 2.5e-5
  max_step: 6.4e-4              # below the Gauss-Seidel stability limit (about 7e-4 s)
  safety: 0.9
stage:
  integrator: rk4
  max_internal_step: 1.0e-4
  position_start: 1.0         # x(0) = [1 0] on both axes
  velocity_start: 0.0
controller:
  k1: 1
  k2: 10
  r: 50
  q11: 50
  q12: 0
  q22: 50
  fuzzy_inputs: state         # z = (x, x')
  theta_start: 0
contour:
  kind: circle
  radius: 1
  angular_speed: 1       # rad/s: delta_phi per sample / sample time
  phase: 0
disturbances:
  x: {kind: constant, value: 10}
  y: {kind: constant, value: 10}
