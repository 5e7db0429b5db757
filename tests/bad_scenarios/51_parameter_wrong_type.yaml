# expect: integrator is Integer; expected a whole number, found 2.5
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
parameters: {stage: {integrator: 2.5}}
