# expect: expected a mapping, found a list
- duration: 1
- step: 1e-3
