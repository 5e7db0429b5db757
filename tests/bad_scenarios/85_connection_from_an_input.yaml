# expect: connection source plant.x.position_start: variable has causality 'parameter', expected 'output'; did you mean x.position, y.position?
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
    - {name: pid_x, fmu: ../../build/fmus/PidController.fmu}
  connections:
    - plant.x.position_start -> pid_x.position
