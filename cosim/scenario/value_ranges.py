"""The valid values of a key of a scenario file, from the tables the readers and the models check with.

A Monte Carlo sweep asks it before drawing: a distribution whose support leaves the range is refused (a
normal on an inertia can draw a negative one).  A stage parameter that follows a signal takes the
parameter's range for the signal's values (a step's ``before`` and ``after``, a constant's ``value``, a
ramp's ``initial``), and the signal's own range for its other keys (a step's ``time`` is >= 0).  A key with
no range of its own here (a Q that must be positive definite as a whole, a duration that must be a whole
number of steps) is checked on each drawn case, which is read like any scenario before any case runs.
"""
from __future__ import annotations

from typing import Any

from cosim.models import adaptive_fuzzy, pid, stage
from cosim.models.ranges import ANY, Range
from cosim.scenario.scenario_loader import NUMBER_RANGES
from cosim.scenario.signal_readers import SIGNAL_RANGES
from cosim.scenario.xy_setup import AXES, MAX_INTERNAL_STEP_RANGE, TIME_VARYING

#: controller kind -> its parameters' ranges
_CONTROLLER_RANGES = {"adaptive_fuzzy": adaptive_fuzzy.RANGES, "pid": pid.RANGES}
#: signal kind -> the keys that are the signal's value (a stage parameter's range applies to them)
_VALUE_KEYS = {"constant": ("value",), "step": ("before", "after"), "ramp": ("initial",)}
_SIGNAL_SECTIONS = ("references", "disturbances", "measurement_noise")


def valid_range(document: dict, key: str) -> Range:
    """The valid values of the dotted ``key`` of the scenario ``document`` (ANY where the key has no range)."""
    parts = key.split(".")
    if len(parts) == 1:
        return NUMBER_RANGES.get(key, ANY)
    section, rest = parts[0], parts[1:]
    if section in _SIGNAL_SECTIONS and len(rest) == 2:
        return SIGNAL_RANGES.get((_kind(document, parts[:-1]), rest[1]), ANY)
    if section not in ("stage", "controller"):
        return ANY
    if rest[0] in AXES and len(rest) > 1:
        rest = rest[1:]
    if section == "controller":
        kind = _mapping(document.get("controller")).get("kind", "adaptive_fuzzy")
        return _CONTROLLER_RANGES.get(kind, {}).get(rest[0], ANY) if len(rest) == 1 else ANY
    if len(rest) == 1:
        return MAX_INTERNAL_STEP_RANGE if rest[0] == "max_internal_step" else stage.RANGES.get(rest[0], ANY)
    if len(rest) == 2 and rest[0] in TIME_VARYING:
        kind = _kind(document, parts[:-1])
        if rest[1] in _VALUE_KEYS.get(kind, ()):
            return stage.RANGES[rest[0]]
        return SIGNAL_RANGES.get((kind, rest[1]), ANY)
    return ANY


def _kind(document: dict, parts: list[str]) -> Any:
    """The ``kind`` of the signal mapping at ``parts`` of the document (None where there is none)."""
    node: Any = document
    for part in parts:
        node = _mapping(node).get(part)
    return _mapping(node).get("kind")


def _mapping(node: Any) -> dict:
    return node if isinstance(node, dict) else {}
