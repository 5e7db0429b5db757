# expect: sweep.samples: expected a whole number from 1 to 10000, found 0
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
sweep:
  samples: 0
  vary:
    stage.x.Fc: {uniform: [0.1, 0.2]}
