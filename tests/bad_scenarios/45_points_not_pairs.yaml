# expect: references.x.points: expected a list of [time, value] pairs of numbers
duration: 1.0
step: 1.0e-3
references:
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
  x: {kind: points, points: [[0, 1], [2]]}
