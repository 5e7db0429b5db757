# expect: stage: belongs to the built-in X-Y system
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
    - {name: pid_x, fmu: ../../build/fmus/PidController.fmu}
  connections:
    - plant.x.position -> pid_x.position
stage: {integrator: rk4}
