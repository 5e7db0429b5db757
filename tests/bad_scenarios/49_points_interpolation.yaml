# expect: references.x.interpolation: expected one of linear, previous, found a string 'cubic'
duration: 1.0
step: 1.0e-3
references:
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
  x: {kind: points, points: [[0, 1], [1, 2]], interpolation: cubic}
