# expect: references.x.terms[1].kind: required key is missing
duration: 1.0
step: 1.0e-3
references:
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
  x: {kind: sum, terms: [{kind: constant, value: 1}, {value: 2}]}
