# expect: recorded variable controler_x.i_q: no instance named 'controler_x' (instances: stage, controller_x, controller_y); did you mean controller_x, controller_y?
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
record: [controler_x.i_q]
