# expect: 65_internal_steps.yaml: line 6, column 3: stage.max_internal_step: duration / max_internal_step = 1 s / 1e-12 s = 1e+12 internal steps of the stage; at most 1e+07 are allowed (limits.internal_steps raises it)
duration: 1.0
step: 1.0e-3
stage:
  integrator: rk4
  max_internal_step: 1.0e-12
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
