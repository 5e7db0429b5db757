"""A scenario's own system: any FMI 2.0 co-simulation FMUs, instances, connections and sources.

    system:
      instances:
        - {name: plant, fmu: ../build/fmus/XYStage.fmu, parameters: {x.Fc: 0.2}, step: 1.0e-4}
        - {name: ctrl, fmu: ../build/fmus/PidController.fmu}
      connections:
        - plant.x.position -> ctrl.position
        - {from: ctrl.i_q, to: plant.x.i_q, approximation: linear}
      sources:
        - {target: ctrl.reference_position, signal: {kind: sine, amplitude: 1, angular_frequency: 1}}
        - {target: ctrl.reference_velocity, signal: {kind: sine, amplitude: 1, angular_frequency: 1},
           derivative: true}

FMU paths are relative to the scenario file.  Here the file is checked for
form; the execution checks everything against the FMUs' modelDescriptions
before any instance steps: names, causality (an output feeds an input), type
(Real) and one source per input.  ``parameters.py`` checks the values.
"""
from __future__ import annotations

import re
from typing import Any

from cosim.master.history import APPROXIMATIONS
from cosim.master.system_spec import Connection, InstanceSpec, Source, SystemSpec, VariableRef
from cosim.models.signals import TextSteps
from cosim.scenario.reader import Reader, describe
from cosim.scenario.signal_readers import read_signal

SYSTEM_KEYS = ("instances", "connections", "sources")
INSTANCE_KEYS = ("name", "fmu", "parameters", "step")
CONNECTION_KEYS = ("from", "to", "approximation")
SOURCE_KEYS = ("name", "target", "signal", "derivative")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_ARROW = re.compile(r"^\s*([^\s]+)\s*->\s*([^\s]+)\s*$")


def read_system(r: Reader) -> SystemSpec:
    """The ``system`` section that ``r`` reads."""
    r.check_keys(SYSTEM_KEYS)
    base = r.path.parent
    instances = []
    for i, item in enumerate(_list(r, "instances", required=True)):
        sub = r.at(item, f"{r.key('instances')}[{i}]")
        sub.check_keys(INSTANCE_KEYS)
        name = sub.text("name")
        if not _NAME.match(name):
            sub.fail(f"expected an instance name (letters, digits, _), found {describe(name)}", "name")
        if name in {spec.name for spec in instances}:
            sub.fail(f"a second instance named {name!r}", "name")
        fmu = sub.text("fmu")
        if not fmu:
            sub.fail("required key is missing (expected the path of an FMU)", "fmu")
        path = base / fmu
        if not path.is_file():
            sub.fail(f"FMU not found: {path}", "fmu")
        parameters = sub.child("parameters")
        for key, value in parameters.data.items():
            if not isinstance(key, str) or not isinstance(value, (bool, int, float, str)):
                parameters.fail(f"expected 'variable: value' with a number, true/false or text, found "
                                f"{describe(key)}: {describe(value)}")
        step = sub.number("step", positive=True) if sub.has("step") else None
        instances.append(InstanceSpec(name, path, dict(parameters.data), step))
    connections = []
    for i, item in enumerate(_list(r, "connections")):
        key = f"{r.key('connections')}[{i}]"
        if isinstance(item, str):
            match = _ARROW.match(item)
            if not match:
                r.fail(f"expected 'instance.output -> instance.input', found {describe(item)}", f"connections[{i}]")
            source, target, approximation = match.group(1), match.group(2), "zoh"
        else:
            sub = r.at(item, key)
            sub.check_keys(CONNECTION_KEYS)
            source, target = sub.text("from"), sub.text("to")
            approximation = sub.string("approximation", tuple(APPROXIMATIONS), "zoh")
        connections.append(Connection(_ref(r, source, f"connections[{i}]"),
                                      _ref(r, target, f"connections[{i}]"), APPROXIMATIONS[approximation]))
    sources = []
    for i, item in enumerate(_list(r, "sources")):
        sub = r.at(item, f"{r.key('sources')}[{i}]")
        sub.check_keys(SOURCE_KEYS)
        target = _ref(sub, sub.text("target"), "target")
        derivative = sub.data.get("derivative", False)
        if not isinstance(derivative, bool):
            sub.fail(f"expected true or false, found {describe(derivative)}", "derivative")
        if not sub.has("signal"):
            sub.fail("required key is missing (expected a signal mapping with 'kind')", "signal")
        signal = read_signal(sub.child("signal"), texts=True)
        if derivative and isinstance(signal, TextSteps):
            sub.fail("a table of texts has no derivative: expected false", "derivative")
        sources.append(Source(sub.text("name", f"source.{target}"), target, signal, derivative))
    return SystemSpec(tuple(instances), tuple(connections), tuple(sources))


def _list(r: Reader, key: str, required: bool = False) -> list:
    value = r.data.get(key, [] if not required else None)
    if not isinstance(value, list) or (required and not value):
        r.fail(f"expected a {'non-empty ' if required else ''}list, found {describe(value)}", key)
    return value


def _ref(r: Reader, text: Any, key: str) -> VariableRef:
    if not isinstance(text, str) or "." not in text:
        r.fail(f"expected 'instance.variable', found {describe(text)}", key)
    instance, variable = text.split(".", 1)
    return VariableRef(instance, variable)
