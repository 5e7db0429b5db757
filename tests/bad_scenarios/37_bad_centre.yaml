# expect: contour.centre: expected a list of two finite numbers [X, Y]
duration: 1.0
step: 1.0e-3
contour: {kind: circle, radius: 1, angular_speed: 1, centre: [0]}
