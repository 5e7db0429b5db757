# Section 4 of "Adaptive Fuzzy Control for Linear Motion Stage", as printed.
#
# - References as printed: X = 1*sin(t) and Y = 1*sin(t) (so the "contour"
#   is a line; paper_circle.yaml is the circle the text describes).
# - Controller: k1 = 1, k2 = 10 in A = [[0, 1], [-k2, -k1]], r = 50, Q = diag(50, 50),
#   fuzzy inputs (x, x'), theta(0) = 0.  x(0) = [1 0] on both axes.
# - "The external disturbance is set to 10": read as a constant load torque
#   T_L = 10 N m on both axes from t = 0.
# - Horizon: the paper does not state it; Fig. 1 and the text ("after two
#   seconds") suggest a few periods of sin(t).  10 s here; eq. 21 is taken over
#   every communication point of the whole run (metrics.start = 0).
# - Step: the adaptive loop is high-gain (b r ~ 1.7e4 with b = Kt/J), so a
#   sampled loop goes unstable at steps that look small.  Measured with these
#   FMUs and gains (paper_circle.yaml, 4 s runs; largest stable / first
#   diverging step): Gauss-Seidel 6.7e-4 / 8.0e-4, Jacobi 2.8e-4 / 3.4e-4.
#   2e-4 s keeps a margin > 3 under Gauss-Seidel and changes the eq. 21 values
#   by < 1e-3 against 5e-5 s (README, "Choosing the step").
name: paper
description: "Section 4 as printed (sin on both axes, k1 = 1, k2 = 10, T_L = 10 N m)"
duration: 10.0
step: 2.0e-4
coupling: gauss-seidel        # order: stage, controller_x, controller_y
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
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: sine, amplitude: 1, angular_frequency: 1}
disturbances:
  x: {kind: constant, value: 10}
  y: {kind: constant, value: 10}
