# expect: connection source plant.x.i_q: variable has causality 'input', expected 'output'
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
    - {name: pid_x, fmu: ../../build/fmus/PidController.fmu}
  connections:
    - plant.x.i_q -> pid_x.position
