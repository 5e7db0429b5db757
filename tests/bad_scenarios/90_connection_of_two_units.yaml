# expect: 90_connection_of_two_units.yaml: line 10, column 7: system.connections[1]: connection plant.x.position -> pid_x.velocity: plant.x.position is in rad, pid_x.velocity is in rad/s; a connection joins variables of the same unit (or one without a unit)
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
    - {name: pid_x, fmu: ../../build/fmus/PidController.fmu}
  connections:
    - plant.x.position -> pid_x.position
    - plant.x.position -> pid_x.velocity
