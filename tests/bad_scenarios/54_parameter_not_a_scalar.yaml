# expect: parameters.controller_x.k1: expected a number, true/false or text, found a list
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
parameters: {controller_x: {k1: [1, 2]}}
