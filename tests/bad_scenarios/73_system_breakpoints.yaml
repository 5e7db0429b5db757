# expect: 73_system_breakpoints.yaml: line 10, column 7: system.sources[1].signal: the sources have 2e+07 breakpoints in the run, 2e+07 of them here; at most 1.5e+07 are allowed (limits.breakpoints raises it)
duration: 10.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
  sources:
    - {target: plant.x.T_L, signal: {kind: step, time: 0.5, after: 0.01}}
    - target: plant.y.T_L
      signal: {kind: triangle, amplitude: 0.01, period: 1.0e-6}
limits: {breakpoints: 1.5e7}
