# expect: sweep.vary.stage.x.Fc: expected one distribution of uniform, normal, lognormal, found 2
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
sweep:
  samples: 3
  vary:
    stage.x.Fc: {uniform: [0.1, 0.2], normal: [0.15, 0.02]}
