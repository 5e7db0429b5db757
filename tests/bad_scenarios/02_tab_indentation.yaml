# expect: invalid YAML
references:
	x: {kind: sine}
