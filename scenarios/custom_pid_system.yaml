# A system of the scenario's own: the X-Y stage FMU and two PID controller
# FMUs, with every instance, connection and source written out, as a user
# would wire any FMI 2.0 co-simulation FMUs.  Only the X axis is driven (a
# sine); the Y axis holds 0.  FMU paths are relative to this file.
# Columns are named after the instances (plant.x.position, ...); without the
# built-in names there is no eq. 21 and no Fig. 1 plot.
name: custom_pid_system
description: "The stage and two PID controllers wired by hand"
duration: 5.0
step: 2.0e-4
coupling: jacobi
system:
  instances:
    - {name: plant, fmu: ../build/fmus/XYStage.fmu, parameters: {x.position_start: 0.0, y.position_start: 0.0}}
    - {name: pid_x, fmu: ../build/fmus/PidController.fmu, parameters: {kp: 100, ki: 500, kd: 4}}
    - {name: pid_y, fmu: ../build/fmus/PidController.fmu}
  connections:
    - plant.x.position -> pid_x.position
    - plant.x.velocity -> pid_x.velocity
    - {from: pid_x.i_q, to: plant.x.i_q, approximation: linear}
    - plant.y.position -> pid_y.position
    - plant.y.velocity -> pid_y.velocity
    - pid_y.i_q -> plant.y.i_q
  sources:
    - {name: reference.x.position, target: pid_x.reference_position,
       signal: {kind: sine, amplitude: 0.5, angular_frequency: 2}}
    - {name: reference.x.velocity, target: pid_x.reference_velocity, derivative: true,
       signal: {kind: sine, amplitude: 0.5, angular_frequency: 2}}
    - {name: load.x, target: plant.x.T_L, signal: {kind: constant, value: 2}}
record: [pid_x.integral]
