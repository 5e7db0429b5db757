# A trajectory from a CSV file: data/square_path.csv visits the corners of a
# unit square, 2.5 s per side with a smooth (cosine) blend; linear
# interpolation between its samples (every 0.1 s, on the step grid; off it
# the master would land on each).  PID control.
name: csv_trajectory
description: "A square path from data/square_path.csv, PID control"
duration: 10.0
step: 2.0e-4
stage:
  integrator: rk4
  max_internal_step: 1.0e-4
  position_start: 0.0
  velocity_start: 0.0
controller: {kind: pid, kp: 100, ki: 500, kd: 4}
references:
  x: {kind: table, file: data/square_path.csv, column: x}
  y: {kind: table, file: data/square_path.csv, column: y}
