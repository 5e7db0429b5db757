# expect: (sweep case #1): stage.x.Fc.kind: required key is missing (expected one of constant, step, ramp, sine, cosine, square, triangle, chirp, points, table, noise, sum, product)
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
sweep:
  samples: 3
  vary:
    stage.x.Fc.time: {uniform: [0.1, 0.2]}
