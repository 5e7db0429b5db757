"""The built-in system: the X-Y stage FMU with one adaptive fuzzy controller per axis.

    stage.<a>.position -> controller_<a>.position
    stage.<a>.velocity -> controller_<a>.velocity
    controller_<a>.i_q -> stage.<a>.i_q
    sources: reference position and velocity -> controller_<a>, disturbance -> stage.<a>.T_L
"""
from __future__ import annotations

from pathlib import Path

from .errors import ScenarioError
from .fmu_build import DEFAULT_FMU_DIR, fmu_path
from .history import APPROXIMATIONS
from .scenario import AXES, Scenario
from .system import Connection, InstanceSpec, Source, SystemSpec, VariableRef

STAGE = "stage"


def controller_name(axis: str) -> str:
    return f"controller_{axis}"


def build_system(scenario: Scenario, fmu_dir: Path | None = None) -> SystemSpec:
    fmu_dir = Path(fmu_dir or scenario.fmu_dir or DEFAULT_FMU_DIR)
    names = [STAGE, *(controller_name(a) for a in AXES)]
    for name in scenario.instance_steps:
        if name not in names:
            raise ScenarioError(str(scenario.path), f"instance_steps.{name}",
                                f"no such instance; the instances are {', '.join(names)}")
    steps = scenario.instance_steps
    instances = [InstanceSpec(STAGE, fmu_path("XYStage", fmu_dir), dict(scenario.stage_parameters), steps.get(STAGE))]
    links: list[tuple[VariableRef, VariableRef]] = []
    sources: list[Source] = []
    for axis in AXES:
        ctrl = controller_name(axis)
        instances.append(InstanceSpec(ctrl, fmu_path("AdaptiveFuzzyController", fmu_dir),
                                      dict(scenario.controller_parameters[axis]), steps.get(ctrl)))
        for quantity in ("position", "velocity"):
            links.append((VariableRef(STAGE, f"{axis}.{quantity}"), VariableRef(ctrl, quantity)))
        links.append((VariableRef(ctrl, "i_q"), VariableRef(STAGE, f"{axis}.i_q")))
        reference = scenario.references[axis]
        sources += [
            Source(f"reference.{axis}.position", VariableRef(ctrl, "reference_position"), reference),
            Source(f"reference.{axis}.velocity", VariableRef(ctrl, "reference_velocity"), reference, derivative=True),
            Source(f"disturbance.{axis}", VariableRef(STAGE, f"{axis}.T_L"), scenario.disturbances[axis]),
        ]
    targets = {str(target) for _, target in links}
    for key in scenario.approximation:
        if key != "default" and key not in targets:
            raise ScenarioError(str(scenario.path), f"approximation.{key}",
                                f"no connection feeds this input; connected inputs: {', '.join(sorted(targets))}")
    kind = scenario.approximation
    connections = [Connection(source, target, APPROXIMATIONS[kind.get(str(target), kind["default"])])
                   for source, target in links]
    return SystemSpec(tuple(instances), tuple(connections), tuple(sources))
