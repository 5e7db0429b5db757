"""The scenario language: YAML files read with positions, validated into a ``Scenario``, sweeps expanded,
and the JSON Schema of the format."""
