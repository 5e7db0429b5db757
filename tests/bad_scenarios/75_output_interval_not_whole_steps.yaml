# expect: 75_output_interval_not_whole_steps.yaml: line 4, column 1: output_interval: expected a whole number of communication steps (0.001 s), found 0.0025 s
duration: 1.0
step: 1.0e-3
output_interval: 2.5e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
