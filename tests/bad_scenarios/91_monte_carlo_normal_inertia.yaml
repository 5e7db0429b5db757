# expect: line 11, column 5: sweep.vary.stage.x.J: stage.x.J must be > 0, but normal [0.0029, 0.0005] can draw values outside that range; truncate it with min or max inside the range
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
sweep:
  samples: 3
  seed: 1
  vary:
    stage.x.J: {normal: [2.9e-3, 5.0e-4]}
