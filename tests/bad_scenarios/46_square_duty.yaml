# expect: references.x.duty: expected a number > 0 and < 1, found 1.5
duration: 1.0
step: 1.0e-3
references:
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
  x: {kind: square, amplitude: 1, period: 1, duty: 1.5}
