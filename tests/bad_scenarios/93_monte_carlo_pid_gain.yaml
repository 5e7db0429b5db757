# expect: sweep.vary.controller.kd: controller.kd must be >= 0, but uniform [-1, 8] can draw values outside that range; truncate it with min or max inside the range
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
controller: {kind: pid, kp: 100, ki: 500, kd: 4}
sweep:
  samples: 3
  vary:
    controller.kd: {uniform: [-1, 8]}
