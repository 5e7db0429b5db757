"""The built-in system: the X-Y stage FMU with one adaptive fuzzy controller per axis.

    stage.<a>.position -> controller_<a>.position
    stage.<a>.velocity -> controller_<a>.velocity
    controller_<a>.i_q -> stage.<a>.i_q
    sources: reference position and velocity -> controller_<a>, disturbance -> stage.<a>.T_L
"""
from __future__ import annotations

from pathlib import Path

from cosim.errors import ScenarioError, close_matches
from cosim.fmu_build import DEFAULT_FMU_DIR, fmu_path
from cosim.master.history import APPROXIMATIONS
from cosim.master.system_spec import Connection, InstanceSpec, Source, SystemSpec, VariableRef
from cosim.scenario.settings import Scenario
from cosim.scenario.xy_setup import AXES, CONTROLLER_KINDS
from cosim.xy.names import MEASURED, STAGE, STAGE_MODEL, controller_name, disturbance, reference, reference_velocity


def build_system(scenario: Scenario, fmu_dir: Path | None = None) -> SystemSpec:
    """The built-in system, or the scenario's own (``system:``; its FMU paths are its own)."""
    if scenario.own_system is not None:
        return scenario.own_system
    setup = scenario.xy
    fmu_dir = Path(fmu_dir or setup.fmu_dir or DEFAULT_FMU_DIR)
    names = [STAGE, *(controller_name(a) for a in AXES)]
    for key, mapping in (("instance_steps", setup.instance_steps), ("parameters", setup.parameters)):
        for name in mapping:
            if name not in names:
                raise ScenarioError(str(scenario.path), f"{key}.{name}",
                                    f"no such instance; the instances are {', '.join(names)}"
                                    f"{close_matches(name, names)}")
    steps = setup.instance_steps
    extra = setup.parameters
    instances = [InstanceSpec(STAGE, fmu_path(STAGE_MODEL, fmu_dir),
                              {**setup.stage_parameters, **extra.get(STAGE, {})}, steps.get(STAGE))]
    links: list[tuple[VariableRef, VariableRef]] = []
    sources: list[Source] = []
    for axis in AXES:
        ctrl = controller_name(axis)
        instances.append(InstanceSpec(ctrl, fmu_path(CONTROLLER_KINDS[setup.controller_kind][0], fmu_dir),
                                      {**setup.controller_parameters[axis], **extra.get(ctrl, {})},
                                      steps.get(ctrl)))
        for quantity in MEASURED:
            links.append((VariableRef(STAGE, f"{axis}.{quantity}"), VariableRef(ctrl, quantity)))
        links.append((VariableRef(ctrl, "i_q"), VariableRef(STAGE, f"{axis}.i_q")))
        path = setup.references[axis]
        sources += [
            Source(reference(axis), VariableRef(ctrl, "reference_position"), path),
            Source(reference_velocity(axis), VariableRef(ctrl, "reference_velocity"), path, derivative=True),
            Source(disturbance(axis), VariableRef(STAGE, f"{axis}.T_L"), setup.disturbances[axis]),
        ]
    sources += [Source(f"{STAGE}.{name}", VariableRef(STAGE, name), signal)
                for name, signal in setup.stage_signals.items()]
    targets = {str(target) for _, target in links}
    for key in setup.approximation:
        if key != "default" and key not in targets:
            raise ScenarioError(str(scenario.path), f"approximation.{key}",
                                f"no connection feeds this input; connected inputs: {', '.join(sorted(targets))}"
                                f"{close_matches(key, sorted(targets))}")
    kind = setup.approximation
    noise = {VariableRef(controller_name(a), "position"): signal for a, signal in setup.measurement_noise.items()}
    connections = [Connection(source, target, APPROXIMATIONS[kind.get(str(target), kind["default"])], noise.get(target))
                   for source, target in links]
    return SystemSpec(tuple(instances), tuple(connections), tuple(sources))
