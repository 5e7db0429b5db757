# expect: the communication step 2 s is longer than the duration 1 s
duration: 1.0
step: 2.0
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
