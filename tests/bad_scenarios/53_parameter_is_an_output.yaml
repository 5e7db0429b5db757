# expect: x.position is output with initial 'calculated'
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
parameters: {stage: {x.position: 1.0}}
