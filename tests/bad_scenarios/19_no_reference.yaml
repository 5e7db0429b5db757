# expect: give either 'references' (one signal per axis) or 'contour'
duration: 1.0
step: 1.0e-3
