# expect: step: expected a finite number, found nan
duration: 1.0
step: .nan
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
