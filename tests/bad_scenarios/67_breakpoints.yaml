# expect: 67_breakpoints.yaml: line 7, column 26: disturbances.x.terms[1]: the sources have 2.2e+07 breakpoints in the run, 2e+07 of them here; at most 1e+07 are allowed (limits.breakpoints raises it)
duration: 10.0
step: 1.0e-3
contour: {kind: circle, radius: 0.01, angular_speed: 0.6283}
disturbances:
  x: {kind: sum, terms: [{kind: step, time: 1, after: 0.01},
                         {kind: square, amplitude: 0.01, period: 1.0e-6}]}
  y: {kind: square, amplitude: 0.01, period: 1.0e-5}
