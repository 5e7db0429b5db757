# expect: instance_steps.ctrl: no such instance; the instances are stage, controller_x, controller_y
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
instance_steps: {ctrl: 2.0e-3}
