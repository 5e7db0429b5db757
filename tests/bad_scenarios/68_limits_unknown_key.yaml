# expect: 68_limits_unknown_key.yaml: line 8, column 3: limits.internal_step: unknown key; did you mean 'internal_steps'?
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
limits:
  internal_step: 2.0e7
