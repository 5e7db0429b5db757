# expect: sweep.controller.k1: unknown key; valid keys: samples, seed, vary
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
sweep:
  samples: 3
  controller.k1: [1, 10]
  vary:
    stage.x.Fc: {uniform: [0.1, 0.2]}
