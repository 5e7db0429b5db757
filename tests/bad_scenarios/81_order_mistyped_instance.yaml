# expect: Gauss-Seidel order ['stage', 'controler_x', 'controller_y'] must name every instance exactly once: ['stage', 'controller_x', 'controller_y']; 'controler_x' is no instance; did you mean controller_x, controller_y?
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
coupling: gauss-seidel
order: [stage, controler_x, controller_y]
