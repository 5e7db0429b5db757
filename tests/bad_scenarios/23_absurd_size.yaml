# expect: steps; at most 5e+07 are allowed
duration: 1.0e6
step: 1.0e-9
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
