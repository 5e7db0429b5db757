# expect: references.x.amplitude: expected a number, found a boolean True
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: true, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
