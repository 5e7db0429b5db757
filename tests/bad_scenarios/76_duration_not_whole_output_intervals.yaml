# expect: 76_duration_not_whole_output_intervals.yaml: line 4, column 1: output_interval: the duration 1 s must be a whole number of output intervals of 0.3 s
duration: 1.0
step: 1.0e-3
output_interval: 0.3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
