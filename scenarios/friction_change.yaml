# A friction change mid-run: "all the parameters in (2) are time-varying".
# The X axis' viscous friction rises from 0.02 to 2 N m s/rad and its Coulomb
# friction from 0.15 to 0.5 N m at t = 5 s (a worn or cold guide); the
# controller has to adapt.  Circle contour, gains as exchanged.
name: friction_change
description: "Circle contour; X friction (Kv, Fc) steps up at 5 s"
duration: 10.0
step: 2.0e-4
stage:
  integrator: rk4
  max_internal_step: 1.0e-4
  x:
    Kv: {kind: step, time: 5.0, before: 0.02, after: 2.0}
    Fc: {kind: step, time: 5.0, before: 0.15, after: 0.5}
controller: {k1: 10, k2: 1}
contour: {kind: circle, radius: 1, angular_speed: 1}
disturbances:
  x: {kind: constant, value: 10}
  y: {kind: constant, value: 10}
