# expect: 71_limits_not_a_number.yaml: line 8, column 3: limits.noise_samples: expected a number, found a string 'many'
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
limits:
  noise_samples: many
