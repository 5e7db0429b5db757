# expect: system.instances[1].fmu: FMU not found
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
    - {name: pid_x, fmu: nowhere.fmu}
