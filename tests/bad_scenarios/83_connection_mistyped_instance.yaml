# expect: connection from plant.x.position to pidx.position: no instance named 'pidx' (instances: plant, pid_x); did you mean pid_x?
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
    - {name: pid_x, fmu: ../../build/fmus/PidController.fmu}
  connections:
    - plant.x.position -> pidx.position
