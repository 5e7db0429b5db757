# expect: three_rows.csv: rows 3, 4 and 5 share t = 0.5: at most two rows may share a time
duration: 1.0
step: 1.0e-3
references:
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
  x: {kind: table, file: three_rows.csv, column: x}
