# expect: 72_system_noise_samples.yaml: line 10, column 16: system.sources[0].signal.sample_time: duration / sample_time = 1 s / 1e-09 s = 1e+09 noise samples; at most 1e+07 are allowed (limits.noise_samples raises it)
duration: 1.0
step: 1.0e-3
system:
  instances:
    - {name: plant, fmu: ../../build/fmus/XYStage.fmu}
  sources:
    - target: plant.x.T_L
      signal: {kind: noise, std: 0.01,
               sample_time: 1.0e-9}
