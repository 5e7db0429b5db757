# expect: system.sources[0].signal.interpolation: texts and true/false values are held from their times: expected previous
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: pid_x, fmu: ../../build/fmus/PidController.fmu}
  sources:
    - {target: pid_x.reference_velocity, signal: {kind: points, points: [[0, a]], interpolation: linear}}
