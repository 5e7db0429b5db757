# expect: system.instances[1].name: a second instance named 'plant'
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
    - {name: plant, fmu: ../../build/fmus/PidController.fmu}
