# A Monte Carlo study of the paper's claim that the adaptive fuzzy controller copes with time-varying
# friction ("all the parameters in (2) are time-varying"): the circle contour with the gains as exchanged
# (k1 = 10, k2 = 1, the reading that comes close to the paper's eq. 21), 200 cases, each with
#   - each axis' inertia J drawn uniformly within +-20 % of Table 1's,
#   - each axis' Coulomb friction Fc stepping up from Table 1's 0.15 N m at a random time to a random size,
#   - the X axis' viscous friction Kv stepping up from 0.02 at a random time of its own to a random size.
# eq. 21 is taken from 1 s on: over the whole run the start transient (Y starts 1 rad off the circle), the
# same in every case, hides the friction's effect (0.0875 nominal against 0.0877 with median steps).
# 5 s at a 4e-4 s step (not paper_circle's 10 s at 2e-4 s) keeps the 200 cases at about 12 min on one free
# core (about 3.5 s a case alone; 26 min on this shared 2-core machine under a load of about 10).
# `cosim run scenarios/robustness.yaml` writes results/robustness/: sweep.csv and sweep.parquet (every drawn
# value, eq. 21, status), summary.csv and summary.json (the quantiles of each eq. 21 figure over the
# complete cases), contour_error_histogram.png and contour_error_scatter.png, and each case's folder.
name: robustness
description: "Circle contour under inertia uncertainty and friction steps of random size and timing"
duration: 5.0
step: 4.0e-4
coupling: gauss-seidel
stage:
  integrator: rk4
  max_internal_step: 2.0e-4
  position_start: 1.0         # x(0) = [1 0] on both axes
  velocity_start: 0.0
  x:
    Fc: {kind: step, time: 3.0, before: 0.15, after: 0.5}
    Kv: {kind: step, time: 3.0, before: 0.02, after: 2.0}
  y:
    Fc: {kind: step, time: 3.0, before: 0.15, after: 0.5}
controller: {k1: 10, k2: 1, r: 50, q11: 50, q12: 0, q22: 50, fuzzy_inputs: state, theta_start: 0}
contour: {kind: circle, radius: 1, angular_speed: 1, phase: 0}
metrics: {start: 1.0}        # eq. 21 after the start transient (the same in every case: y(0) = 1 off the circle)
disturbances:
  x: {kind: constant, value: 10}
  y: {kind: constant, value: 10}
sweep:
  samples: 200
  seed: 1
  vary:
    stage.x.J: {uniform: [2.32e-3, 3.48e-3]}         # Table 1's 2.9e-3 +- 20 %
    stage.y.J: {uniform: [2.232e-3, 3.348e-3]}       # Table 1's 2.79e-3 +- 20 %
    stage.x.Fc.after: {normal: [0.4, 0.15], min: 0.15, max: 1.0}   # N m, from 0.15
    stage.x.Fc.time: {uniform: [0.5, 4.5], round: 1.0e-3}   # s, on a millisecond (a breakpoint at any float
                                                     # time would need a 1e-9 s time base)
    stage.y.Fc.after: {normal: [0.4, 0.15], min: 0.15, max: 1.0}
    stage.y.Fc.time: {uniform: [0.5, 4.5], round: 1.0e-3}
    stage.x.Kv.after: {lognormal: [-1.6, 1.0], max: 3.0}           # N m s/rad, median 0.2, from 0.02
    stage.x.Kv.time: {uniform: [0.5, 4.5], round: 1.0e-3}
