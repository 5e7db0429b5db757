# expect: 69_limits_not_positive.yaml: line 7, column 10: limits.breakpoints: expected a number > 0, found 0
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
limits: {breakpoints: 0}
