# expect: input pid_x.position has two sources
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
    - {name: pid_x, fmu: ../../build/fmus/PidController.fmu}
  connections:
    - plant.x.position -> pid_x.position
    - plant.y.position -> pid_x.position
