"""The modelDescriptions' dependencies are the FMUs' real ones: each known is perturbed and the outputs that move
are those declared (issue 29).

* ``<InitialUnknowns>``: each known of initialization (an input, a parameter, a start value) is changed before
  fmi2ExitInitializationMode, and the outputs read after it: the declared dependencies are the ones that move, in
  one configuration or another (a controller's fuzzy inputs, a generator's signal kinds).
* ``<Outputs>``: each input is changed after initialization and the outputs read at once, with no step: an output
  that moves depends on it directly (the controllers' ``i_q``), a state does not (the stage).
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.fmu_build import fmu_path
from cosim.fmu_guard import variable_table

#: Integer parameters' valid values (a perturbation takes another)
CHOICES = {"integrator": (4, 2, 1), "fuzzy_inputs": (0, 1)}
#: the configurations each FMU is tried in, as start values on top of its defaults (``start``: the start time)
CONFIGURATIONS = {
    "XYStage": [{}],
    "PidController": [{"reference_position": 0.7, "reference_velocity": -0.4, "position": 0.2, "velocity": 0.3,
                       "integral": 0.2}],
    "AdaptiveFuzzyController": [{"fuzzy_inputs": k, "reference_position": 0.7, "reference_velocity": -0.4,
                                 "position": 0.2, "velocity": 0.3,
                                 **{f"theta_start[{i}]": 0.1 * i - 1.3 for i in range(1, 37)}} for k in (0, 1)],
    "TrajectoryGenerator": [{**{f"{c}.kind": kind for c in ("x.reference", "y.reference", "x.disturbance",
                                                            "y.disturbance")},
                             **{f"{c}.{p}": v for c in ("x.reference", "y.reference", "x.disturbance",
                                                        "y.disturbance")
                                for p, v in (("value", 0.8), ("before", -0.3), ("time", step_time),
                                             ("amplitude", 1.1), ("angular_frequency", 0.9), ("phase", 0.4),
                                             ("offset", 0.2))}, "start": 0.7}
                            for kind in (0, 1, 2) for step_time in (0.2, 1.5)],       # a step before or after 0.7 s
}


class Probe:
    """One FMU's instances, made one after another from one extraction."""

    def __init__(self, model: str, fmu_dir: Path) -> None:
        self.fmu = fmu_path(model, fmu_dir)
        self.md = read_model_description(str(self.fmu))
        self.folder = extract(str(self.fmu))
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.count = 0

    def instance(self) -> FMU2Slave:
        self.count += 1
        slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.folder,
                          modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=f"probe{self.count}")
        slave.instantiate()
        return slave

    def set(self, slave: FMU2Slave, values: dict) -> None:
        for name, value in values.items():
            v = self.variables[name]
            if v.type == "Real":
                slave.setReal([v.valueReference], [float(value)])
            else:
                slave.setInteger([v.valueReference], [int(value)])

    def read(self, slave: FMU2Slave, names) -> dict[str, float]:
        return {name: slave.getReal([self.variables[name].valueReference])[0] for name in names}

    def initial(self, values: dict) -> dict[str, float]:
        """The outputs after initialization with ``values`` set before it (``start``: the start time)."""
        values = dict(values)
        start = values.pop("start", 0.0)
        slave = self.instance()
        self.set(slave, values)
        slave.setupExperiment(startTime=start)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        outputs = self.read(slave, self.outputs)
        slave.terminate()
        slave.freeInstance()
        return outputs

    @property
    def outputs(self) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == "output"]

    def knowns(self) -> list[str]:
        """What a host may set before initialization: inputs, parameters, start values (not constants)."""
        table = variable_table_of(self.fmu)
        return [name for _, _, causality, variability, initial, name in table
                if variability != "constant" and (causality == "input" or initial in ("exact", "approx"))]

    def declared(self, element: str) -> dict[str, set[str]]:
        structure = getattr(self.md, element)
        return {u.variable.name: {d.name for d in (u.dependencies or [])} for u in structure}


def variable_table_of(fmu: Path):
    import zipfile
    from xml.etree import ElementTree

    with zipfile.ZipFile(fmu) as archive:
        return variable_table(ElementTree.fromstring(archive.read("modelDescription.xml")))


def perturbed(variable, value: float, start: float = 0.0):
    """Another valid value of ``variable``: the next choice of an Integer, a step's time on the other side of the
    start, else larger or away from 0."""
    if variable.name in CHOICES or variable.name.endswith(".kind"):
        choices = CHOICES.get(variable.name, (0, 1, 2))
        return choices[(choices.index(int(value)) + 1) % len(choices)]
    if variable.name.endswith(".time"):
        return start + 0.3 if value <= start else max(0.0, start - 0.3)
    return value * 1.3 if value else 0.3


def moved(a: dict, b: dict) -> set[str]:
    return {name for name in a if not math.isclose(a[name], b[name], rel_tol=1e-12, abs_tol=1e-15)}


@pytest.mark.parametrize("model", list(CONFIGURATIONS))
def test_the_initial_unknowns_depend_on_exactly_the_knowns_they_declare(fmu_dir, model):
    probe = Probe(model, fmu_dir)
    declared = probe.declared("initialUnknowns")
    assert set(declared) == set(probe.outputs) and all(declared.values())       # every one has its list
    seen: dict[str, set[str]] = {name: set() for name in probe.outputs}
    for configuration in CONFIGURATIONS[model]:
        base = probe.initial(configuration)
        for known in probe.knowns():
            variable = probe.variables[known]
            start = configuration.get(known, float(variable.start))
            changed = perturbed(variable, start, configuration.get("start", 0.0))
            for output in moved(base, probe.initial({**configuration, known: changed})):
                seen[output].add(known)
    for output in probe.outputs:
        assert seen[output] <= declared[output], (output, seen[output] - declared[output])   # nothing undeclared
        assert declared[output] <= seen[output], (output, declared[output] - seen[output])   # nothing made up


@pytest.mark.parametrize("model", list(CONFIGURATIONS))
def test_the_outputs_depend_directly_on_exactly_the_inputs_they_declare(fmu_dir, model):
    probe = Probe(model, fmu_dir)
    declared = probe.declared("outputs")
    inputs = [v.name for v in probe.md.modelVariables if v.causality == "input"]
    seen: dict[str, set[str]] = {name: set() for name in probe.outputs}
    for configuration, known in itertools.product(CONFIGURATIONS[model], inputs or [None]):
        if known is None:
            continue
        slave = probe.instance()
        values = dict(configuration)
        start = values.pop("start", 0.0)
        probe.set(slave, values)
        slave.setupExperiment(startTime=start)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        before = probe.read(slave, probe.outputs)
        probe.set(slave, {known: perturbed(probe.variables[known], configuration.get(known, 0.0))})
        for output in moved(before, probe.read(slave, probe.outputs)):
            seen[output].add(known)
        slave.terminate()
        slave.freeInstance()
    assert seen == declared
