# expect: instance 'pid_x' (PidController.fmu) has no variable 'reference_positon'; did you mean reference_position, reference_velocity?
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
    - {name: pid_x, fmu: ../../build/fmus/PidController.fmu}
  connections:
    - plant.x.position -> pid_x.position
  sources:
    - {target: pid_x.reference_positon, signal: {kind: constant, value: 1}}
