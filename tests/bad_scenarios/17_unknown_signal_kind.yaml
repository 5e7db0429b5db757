# expect: references.x.kind: expected one of constant, step, ramp, sine, cosine, square, triangle, chirp, points, table, noise, sum, product, found a string 'sawtooth'
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sawtooth, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
