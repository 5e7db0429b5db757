"""The JSON Schema of scenario files, for editors that complete and check YAML (``cosim schema``).

It is built from the key tables the readers check against (``scenario_loader.py``, ``settings.py``, ``limits.py``,
``signal_readers.py``, ``xy_setup.py``, ``system_section.py``, ``monte_carlo.py``, ``distributions.py``), so a key the
loader takes is in the schema and a key it refuses is not.  The schema checks form: keys, types, required
keys, the signal kinds.  The loader checks the rest: ranges, consistency, the FMUs.
"""
from __future__ import annotations

from typing import Any

from cosim.master.history import APPROXIMATIONS
from cosim.scenario import distributions, limits, scenario_loader, settings, signal_readers
from cosim.scenario import monte_carlo as mc
from cosim.scenario import system_section as cs
from cosim.scenario import xy_setup as xy

NUMBER = {"type": "number"}
TEXT = {"type": "string"}
SIGNAL = {"$ref": "#/$defs/signal"}
NAMES = {"type": "array", "items": TEXT}
SCALAR = {"type": ["number", "boolean", "string"]}

#: signal keys that are not numbers
_SIGNAL_TYPES: dict[str, dict] = {
    "kind": TEXT, "file": TEXT, "column": TEXT, "interpolation": {"enum": ["linear", "previous"]},
    "breakpoints": {"enum": ["rows", "jumps"]},
    "points": {"type": "array", "minItems": 1, "items": {"type": "array", "minItems": 2, "maxItems": 2,
                                                          "prefixItems": [NUMBER, {"type": ["number", "string"]}]}},
    "terms": {"type": "array", "items": SIGNAL, "minItems": 1},
    "factors": {"type": "array", "items": SIGNAL, "minItems": 1},
    "seed": {"type": "integer", "minimum": 0},
}


def _object(properties: dict[str, Any], required: tuple[str, ...] = ()) -> dict:
    schema = {"type": "object", "properties": properties, "additionalProperties": False}
    if required:
        schema["required"] = list(required)
    return schema


def _signal(kind: str) -> dict:
    properties = {key: _SIGNAL_TYPES.get(key, NUMBER) for key in signal_readers.SIGNAL_KEYS[kind]}
    properties["kind"] = {"const": kind}
    return _object(properties, ("kind",))


def _stage() -> dict:
    axis_value = {key: ({"oneOf": [NUMBER, SIGNAL]} if key in xy.TIME_VARYING else NUMBER)
                  for key in xy.STAGE_AXIS_KEYS}
    properties = {key: axis_value.get(key, NUMBER) for key in xy.STAGE_KEYS}
    properties["integrator"] = {"enum": list(xy.INTEGRATORS)}
    properties.update({axis: _object(axis_value) for axis in xy.AXES})
    return _object(properties)


def _controller() -> dict:
    variants = []
    for kind, (_, keys) in xy.CONTROLLER_KINDS.items():
        per_axis = {key: NUMBER for key in keys}
        if "fuzzy_inputs" in per_axis:
            per_axis["fuzzy_inputs"] = {"enum": list(xy.FUZZY_INPUTS)}
        properties = {"kind": {"const": kind}, **per_axis, **{axis: _object(per_axis) for axis in xy.AXES}}
        variants.append(_object(properties, () if kind == "adaptive_fuzzy" else ("kind",)))
    return {"oneOf": variants}


def _axes(required: bool) -> dict:
    return _object({axis: SIGNAL for axis in xy.AXES}, xy.AXES if required else ())


def _system() -> dict:
    instance = _object({"name": TEXT, "fmu": TEXT, "parameters": {"type": "object", "additionalProperties": SCALAR},
                        "step": NUMBER}, ("name", "fmu"))
    assert set(instance["properties"]) == set(cs.INSTANCE_KEYS)
    connection = {"oneOf": [{"type": "string", "pattern": r"^\s*\S+\s*->\s*\S+\s*$"},
                            _object({"from": TEXT, "to": TEXT, "approximation": {"enum": list(APPROXIMATIONS)}},
                                    ("from", "to"))]}
    source = _object({"name": TEXT, "target": TEXT, "signal": SIGNAL, "derivative": {"type": "boolean"}},
                     ("target", "signal"))
    assert set(source["properties"]) == set(cs.SOURCE_KEYS)
    return _object({"instances": {"type": "array", "items": instance, "minItems": 1},
                    "connections": {"type": "array", "items": connection},
                    "sources": {"type": "array", "items": source}}, ("instances",))


def _monte_carlo() -> dict:
    pair = {"type": "array", "items": NUMBER, "minItems": 2, "maxItems": 2}
    distribution = _object({key: pair if key in distributions.KINDS else NUMBER
                            for key in distributions.DISTRIBUTION_KEYS})
    distribution["oneOf"] = [{"required": [kind]} for kind in distributions.KINDS]
    return _object({"samples": {"type": "integer", "minimum": 1}, "seed": {"type": "integer", "minimum": 0},
                    "vary": {"type": "object", "additionalProperties": distribution, "minProperties": 1}},
                   ("samples", "vary"))


def _top() -> dict[str, dict]:
    return {
        "name": TEXT, "description": TEXT, "duration": NUMBER, "stop_time": NUMBER, "step": NUMBER,
        "coupling": {"enum": list(settings.COUPLINGS)}, "order": NAMES, "stage": _stage(), "controller": _controller(),
        "references": _axes(True), "contour": _object(
            {key: ({"const": "circle"} if key == "kind" else
                   {"type": "array", "items": NUMBER, "minItems": 2, "maxItems": 2} if key == "centre" else NUMBER)
             for key in xy.CONTOUR_KEYS}, ("kind", "radius")),
        "disturbances": _axes(False), "metrics": _object({key: NUMBER for key in settings.METRICS_KEYS}),
        "divergence_limit": NUMBER, "step_timeout": NUMBER, "output_interval": NUMBER, "fmu_dir": TEXT, "record": NAMES,
        "strict_fmus": {"type": "boolean"}, "start_time": NUMBER,
        "instance_steps": {"type": "object", "additionalProperties": NUMBER},
        "approximation": {"oneOf": [{"enum": list(APPROXIMATIONS)},
                                    {"type": "object", "additionalProperties": {"enum": list(APPROXIMATIONS)}}]},
        "step_control": _object({key: NUMBER for key in settings.STEP_CONTROL_KEYS}, ("rtol", "atol", "max_step")),
        "parameters": {"type": "object", "additionalProperties": {"type": "object", "additionalProperties": SCALAR}},
        "measurement_noise": _axes(False), "system": _system(),
        "limits": _object({key: {"type": "integer", "minimum": 1} if key == "fmu_unpacked_bytes"
                           else {"type": "number", "exclusiveMinimum": 0} for key in limits.LIMIT_KEYS}),
    }


def scenario_schema() -> dict:
    top = _top()
    if set(top) != set(scenario_loader.TOP_KEYS):       # a key the loader takes must be in the schema, and no other
        raise AssertionError(f"schema and loader differ: {sorted(set(top) ^ set(scenario_loader.TOP_KEYS))}")
    top["sweep"] = {"oneOf": [{"type": "object", "additionalProperties": {"type": "array", "minItems": 1},
                               "minProperties": 1, "not": {"anyOf": [{"required": [k]} for k in mc.MONTE_CARLO_KEYS]}},
                              _monte_carlo()]}
    schema = _object(top, ("step",))
    schema["oneOf"] = [{"required": ["duration"]}, {"required": ["stop_time"]}]
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "cosim scenario file", **schema,
            "$defs": {"signal": {"oneOf": [_signal(kind) for kind in signal_readers.SIGNAL_KINDS]}}}
