# expect: references.x.seed: expected a whole number >= 0, found a number 1.5
duration: 1.0
step: 1.0e-3
references:
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
  x: {kind: noise, std: 0.1, sample_time: 0.01, seed: 1.5}
