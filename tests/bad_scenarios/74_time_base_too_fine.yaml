# expect: 74_time_base_too_fine.yaml: line 8, column 3: references.y: the breakpoints 0.0212766, 0.0232558, 0.0243902, 0.027027, 0.0322581 s and the step 0.001 s need a time base finer than the duration allows
duration: 1.0
step: 1.0e-3
references:
  x: {kind: points, points: [[0, 0], [0.5, 1], [2, 0]]}
  # times 1/47, 1/43, ..., 1/7 s are no decimals: with a step of 1 ms they need a tick of
  # 1 ms / (7 * 11 * ... * 47), and a run of 1 s would be 2e19 ticks long
  y:
    kind: points
    points: [[0.02127659574468085, 0], [0.023255813953488372, 1], [0.024390243902439025, 0],
             [0.02702702702702703, 1], [0.03225806451612903, 0], [0.034482758620689655, 1],
             [0.043478260869565216, 0], [0.05263157894736842, 1], [0.058823529411764705, 0],
             [0.07692307692307693, 1], [0.09090909090909091, 0], [0.14285714285714285, 1]]
