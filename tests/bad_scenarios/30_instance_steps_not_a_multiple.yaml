# expect: instance_steps.controller_x: 0.0025 s is not a whole multiple of the base step
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
instance_steps: {controller_x: 2.5e-3}
