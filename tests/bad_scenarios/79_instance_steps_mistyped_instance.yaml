# expect: instance_steps.controler_y: no such instance; the instances are stage, controller_x, controller_y; did you mean controller_y, controller_x?
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
instance_steps: {controler_y: 2.0e-3}
