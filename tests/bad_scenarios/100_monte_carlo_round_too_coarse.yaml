# expect: sweep.vary.stage.x.Fc.round: no multiple of 0.1 lies in >= 0.11 and <= 0.12
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
sweep:
  samples: 3
  vary:
    stage.x.Fc: {uniform: [0.11, 0.12], round: 0.1}
