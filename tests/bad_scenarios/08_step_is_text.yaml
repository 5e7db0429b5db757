# expect: step: expected a number, found a string 'fast'
duration: 1.0
step: fast
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
