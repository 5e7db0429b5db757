# expect: sweep.vary.stage.x.Fc: min 0.3 and max 0.2 leave no values of normal [0.15, 0.02] to draw
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
sweep:
  samples: 3
  vary:
    stage.x.Fc: {normal: [0.15, 0.02], min: 0.3, max: 0.2}
