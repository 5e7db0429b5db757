# expect: references.x.points: these points hold texts ('a' is no number); numbers are expected here
duration: 1.0
step: 1.0e-3
references:
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
  x: {kind: points, points: [[0, a], [0.5, b]]}
