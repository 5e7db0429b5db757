# expect: 70_limits_bytes_not_whole.yaml: line 8, column 3: limits.fmu_unpacked_bytes: expected a whole number of bytes, found 1.5
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
limits:
  fmu_unpacked_bytes: 1.5
