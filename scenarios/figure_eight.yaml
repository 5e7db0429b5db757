# A figure-eight contour: X = sin(t), Y = 0.5 sin(2 t), a lemniscate-like
# path that reverses each axis at different times.  Gains as exchanged.
name: figure_eight
description: "Figure-eight contour X = sin t, Y = 0.5 sin 2t"
duration: 10.0
step: 2.0e-4
stage:
  integrator: rk4
  max_internal_step: 1.0e-4
  position_start: 0.0
  velocity_start: 0.0
controller: {k1: 10, k2: 1}
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: sine, amplitude: 0.5, angular_frequency: 2}
disturbances:
  x: {kind: constant, value: 10}
  y: {kind: constant, value: 10}
