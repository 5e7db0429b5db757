# expect: contour.radius: expected a number > 0, found -1
duration: 1.0
step: 1.0e-3
contour: {kind: circle, radius: -1, angular_speed: 1}
