# expect: the duration 1 s must be a whole number of steps of 0.3 s
duration: 1.0
step: 0.3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
