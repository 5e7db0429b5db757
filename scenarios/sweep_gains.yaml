# A sweep: paper_circle for every combination of k1 in {1, 10} and k2 in
# {10, 1} (the gains as printed, exchanged, and both mixed pairs), with and
# without the X disturbance: 8 cases.  `cosim run` writes each case to results/sweep_gains/<case>/
# and one table, results/sweep_gains/sweep.csv.  Keys are dotted paths of
# this file; every combination of the listed values is one case.
name: sweep_gains
description: "paper_circle over both readings of the gains and two disturbance levels: one metrics table"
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
sweep:
  controller.k1: [1, 10]
  controller.k2: [10, 1]
  disturbances.x.value: [0, 10]
