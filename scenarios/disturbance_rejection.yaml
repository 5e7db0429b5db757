# Disturbance rejection: the stage holds position 0 while the load torque
# steps from 0 to 10 N m at 1 s and to -5 N m at 3 s (X), and oscillates as
# 5 sin(10 t) on top of 5 N m (Y).  Adaptive fuzzy control, gains as exchanged.
name: disturbance_rejection
description: "Hold position 0 against load steps (X) and a sinusoidal load (Y)"
duration: 5.0
step: 2.0e-4
stage:
  integrator: rk4
  max_internal_step: 1.0e-4
  position_start: 0.0
  velocity_start: 0.0
controller: {k1: 10, k2: 1}
references:
  x: {kind: constant, value: 0}
  y: {kind: constant, value: 0}
disturbances:
  x: {kind: sum, terms: [{kind: step, time: 1.0, before: 0, after: 10}, {kind: step, time: 3.0, before: 0, after: -15}]}
  y: {kind: sum, terms: [{kind: constant, value: 5}, {kind: sine, amplitude: 5, angular_frequency: 10}]}
