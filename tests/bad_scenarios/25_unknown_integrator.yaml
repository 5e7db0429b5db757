# expect: stage.integrator: expected one of euler, heun, rk4, found a string 'rk45'
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
stage: {integrator: rk45}
