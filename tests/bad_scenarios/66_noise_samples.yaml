# expect: 66_noise_samples.yaml: line 8, column 5: measurement_noise.x.sample_time: duration / sample_time = 1 s / 1e-09 s = 1e+09 noise samples; at most 1e+07 are allowed (limits.noise_samples raises it)
duration: 1.0
step: 1.0e-3
contour: {kind: circle, radius: 0.01, angular_speed: 6.283}
measurement_noise:
  x:
    kind: noise
    sample_time: 1.0e-9
    std: 1.0e-6
