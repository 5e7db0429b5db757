# Noisy measurement: the controllers see the positions with Gaussian noise
# (standard deviation 1 mrad, a new sample every millisecond, seeded, so
# every run sees the same noise).  Circle contour, gains as exchanged.
# The monolithic model stops at every noise sample: about 7 s per simulated
# second, so compare it on a short horizon (--duration 1).
name: noisy_measurement
description: "Circle contour with 1 mrad measurement noise on both positions"
duration: 10.0
step: 2.0e-4
stage:
  integrator: rk4
  max_internal_step: 1.0e-4
controller: {k1: 10, k2: 1}
contour: {kind: circle, radius: 1, angular_speed: 1}
disturbances:
  x: {kind: constant, value: 10}
  y: {kind: constant, value: 10}
measurement_noise:
  x: {kind: noise, std: 1.0e-3, sample_time: 1.0e-3, seed: 1}
  y: {kind: noise, std: 1.0e-3, sample_time: 1.0e-3, seed: 2}
