# expect: references.x.file: CSV file 
duration: 1.0
step: 1.0e-3
references:
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
  x: {kind: table, file: no_such.csv, column: x}
