# expect: max_step 0.0001 is smaller than min_step 0.001
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
step_control: {rtol: 1e-3, atol: 1e-3, min_step: 1e-3, max_step: 1e-4}
