# expect: sweep.vary.stage.x.Fc.uniform: expected [low, high] with low < high, found [0.2, 0.1]
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
sweep:
  samples: 3
  vary:
    stage.x.Fc: {uniform: [0.2, 0.1]}
