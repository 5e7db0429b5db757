# Step response: from rest at 0, the position reference steps to 0.5 rad at
# t = 0.5 s; no disturbance.  Shows the adaptive controller's transient:
# theta starts at zero, so the first step is taken with no learned model.
# Gains as exchanged (k1 = 10, k2 = 1), the reading nearest the paper.
name: step_response
description: "A 0.5 rad position step at 0.5 s from rest, no disturbance, adaptive fuzzy control"
duration: 4.0
step: 2.0e-4
stage:
  integrator: rk4
  max_internal_step: 1.0e-4
  position_start: 0.0
  velocity_start: 0.0
controller: {k1: 10, k2: 1, r: 50, q11: 50, q12: 0, q22: 50}
references:
  x: {kind: step, time: 0.5, before: 0, after: 0.5}
  y: {kind: constant, value: 0}
