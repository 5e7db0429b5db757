# expect: invalid YAML
duration: 1.0
step: [1.0e-3
