# expect: instance 'controller_x' (AdaptiveFuzzyController.fmu): theta[15] is local with initial 'calculated' and variability 'continuous'; only parameters and start values can be set; did you mean theta_start[15], theta_start[5], theta_start[1]?
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
parameters:
  controller_x: {"theta[15]": 0.1}
