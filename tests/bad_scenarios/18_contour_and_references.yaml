# expect: give either 'references' (one signal per axis) or 'contour', not both
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
contour: {kind: circle, radius: 1, angular_speed: 1}
