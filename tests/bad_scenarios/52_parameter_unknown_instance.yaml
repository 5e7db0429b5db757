# expect: parameters.plant: no such instance; the instances are stage, controller_x, controller_y
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
parameters: {plant: {x.Fc: 0.2}}
