# expect: sweep.vary.stage.x.Fc.time: stage.x.Fc.time must be >= 0, but normal [0.5, 0.2], max: 0.9 can draw values outside that range; truncate it with min or max inside the range
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
stage: {x: {Fc: {kind: step, time: 0.5, before: 0.15, after: 0.5}}}
sweep:
  samples: 3
  seed: 1
  vary:
    stage.x.Fc.time: {normal: [0.5, 0.2], max: 0.9}
