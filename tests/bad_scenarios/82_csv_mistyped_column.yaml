# expect: two_rows.csv has no column 'X' (columns: time, x); did you mean x?
duration: 1.0
step: 1.0e-3
references:
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
  x: {kind: table, file: two_rows.csv, column: X}
