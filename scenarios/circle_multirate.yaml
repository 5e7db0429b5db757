# Multi-rate: the plant at 10 kHz, the controllers at 2.5 kHz, as a sampled
# controller on a finely integrated plant would run.  Otherwise paper_circle.
# - Gauss-Seidel: at each controller step the controller reads the stage's
#   newest state; between controller steps the stage holds the last command.
# - Measured (10 s): contour eq. 21 0.5833 / 0.159, as paper_circle at 2e-4 s
#   single-rate (0.5832).  Stable with controllers at 5e-4 s, diverges at
#   1e-3 s; Jacobi diverges already at 4e-4 s (a one-step delay each way).
name: circle_multirate
description: "paper_circle with the stage at 10 kHz and both controllers at 2.5 kHz (multi-rate)"
duration: 10.0
step: 1.0e-4                  # the base step: the stage steps every tick
coupling: gauss-seidel        # order from the dependency graph: stage, controller_x, controller_y
instance_steps:               # whole multiples of the base step
  controller_x: 4.0e-4
  controller_y: 4.0e-4
approximation: zoh            # per connection: zoh | linear | quadratic, or {default: ..., stage.x.i_q: ...}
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
