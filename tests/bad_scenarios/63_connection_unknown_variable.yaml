# expect: has no variable 'x.pos'; did you mean x.position, x.position_start, x.vs?
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
    - {name: pid_x, fmu: ../../build/fmus/PidController.fmu}
  connections:
    - plant.x.pos -> pid_x.position
