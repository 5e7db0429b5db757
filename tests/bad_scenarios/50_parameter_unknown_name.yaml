# expect: instance 'stage' (XYStage.fmu): no variable 'x.Fcc'; did you mean x.Fc
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
parameters: {stage: {x.Fcc: 0.2}}
