# expect: references.x.breakpoints: expected one of rows, jumps
duration: 1.0
step: 1.0e-3
references:
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
  x: {kind: points, points: [[0, 0], [0.5, 1]], breakpoints: events}
