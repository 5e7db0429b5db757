# Section 4 of the paper with the circle contour it describes:
#   X = R cos(phi), Y = R sin(phi), phi_i = phi_(i-1) + delta_phi, R = 1, at
#   1 rad/s (the angular frequency of the printed sin(t) references).
# - k1 = 1, k2 = 10 in A = [[0, 1], [-k2, -k1]] as printed; fuzzy inputs (x, x').
# - Controller: r = 50, Q = diag(50, 50), theta(0) = 0, x(0) = [1 0] on both axes.
# - "The external disturbance is set to 10": a constant load torque T_L = 10 N m
#   on both axes from t = 0.
# - Horizon: not stated in the paper; 10 s (Fig. 1 shows convergence within
#   about 2 s).  eq. 21 is taken over every communication point (metrics.start = 0).
# - Step: the adaptive loop is high-gain (b r ~ 1.7e4 with b = Kt/J), so a
#   sampled loop goes unstable at steps that look small.  Measured with these
#   FMUs on this scenario (largest stable / first diverging step, 4 s runs):
#   Gauss-Seidel 6.7e-4 / 8.0e-4, Jacobi 2.8e-4 / 3.4e-4.
#   2e-4 s keeps a margin > 3 under Gauss-Seidel and changes the eq. 21
#   values by < 1e-3 against 5e-5 s (README, "Choosing the step").
name: paper_circle
description: "Section 4 with the circle contour X = cos(t), Y = sin(t); k1 = 1, k2 = 10 as printed"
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
contour:
  kind: circle
  radius: 1
  angular_speed: 1       # rad/s: delta_phi per sample / sample time
  phase: 0
disturbances:
  x: {kind: constant, value: 10}
  y: {kind: constant, value: 10}
