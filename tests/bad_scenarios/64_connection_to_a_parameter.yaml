# expect: connection from pid_x.i_q to plant.integrator: variable has causality 'parameter', expected 'input'
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
    - {name: pid_x, fmu: ../../build/fmus/PidController.fmu}
  connections:
    - pid_x.i_q -> plant.integrator
