# expect: references.x.points: expected a list of [time, value] pairs, each value a number (or each a text, for a String input), found a list [[0, 1], [2]]
duration: 1.0
step: 1.0e-3
references:
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
  x: {kind: points, points: [[0, 1], [2]]}
