# expect: approximation.stage.x.iq: no connection feeds this input; connected inputs: controller_x.position, controller_x.velocity, controller_y.position, controller_y.velocity, stage.x.i_q, stage.y.i_q; did you mean stage.x.i_q, stage.y.i_q?
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
approximation: {stage.x.iq: linear}
