# expect: nonmonotonic.csv: times must not go back: row 4 (t = 0.4) comes after row 3 (t = 0.5)
duration: 1.0
step: 1.0e-3
references:
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
  x: {kind: table, file: nonmonotonic.csv, column: x}
