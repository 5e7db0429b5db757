"""An in-process instance for the master's unit tests: no FMU is built or loaded.

``MockFactory`` is an ``InstanceFactory``: it opens a ``MockInstance`` of the
``MockModel`` registered under the FMU file's name.  A model declares its
variables (fmpy ``ScalarVariable`` objects in a real fmpy ``ModelDescription``,
so name checks, causality and output dependencies behave as with an FMU) and
advances with a Python function.  Every instance records each ``do_step`` with
the inputs it held, so a test can assert what the master fed it.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
from fmpy.model_description import CoSimulation, ModelDescription, ScalarVariable, Unknown

from cosim.errors import FmuError, close_matches
from cosim.master.fmi.port import doubles
from cosim.master.system_spec import Connection, InstanceSpec, SystemSpec, VariableRef

#: (values by name, time, step) -> None: advance the values in place over one step
Advance = Callable[[dict[str, float], float, float], None]


@dataclass(frozen=True)
class MockModel:
    name: str
    inputs: Sequence[str]
    outputs: Mapping[str, Sequence[str]]          # output -> the inputs it depends on directly
    parameters: Mapping[str, float]                # name -> default (tunable)
    advance: Advance
    #: outputs computed from the inputs on every read (direct feedthrough): output -> f(values)
    feedthrough: Mapping[str, Callable[[dict[str, float]], float]] = field(default_factory=dict)
    #: parameters that are fixed (the others are tunable)
    fixed: Sequence[str] = ()
    #: parameter -> the output whose initial value it sets (``x_start`` -> ``x``)
    start_of: Mapping[str, str] = field(default_factory=dict)
    can_roll_back: bool = True

    def description(self) -> ModelDescription:
        variables, index = [], {}
        for name in self.parameters:
            variables.append(ScalarVariable(name, len(variables), type="Real", causality="parameter",
                                            variability="fixed" if name in self.fixed else "tunable",
                                            initial="exact", start=str(self.parameters[name])))
        for name in self.inputs:
            variables.append(ScalarVariable(name, len(variables), type="Real", causality="input",
                                            variability="continuous", start="0.0"))
        for name in self.outputs:
            variables.append(ScalarVariable(name, len(variables), type="Real", causality="output",
                                            variability="continuous", initial="calculated"))
        index = {v.name: v for v in variables}
        outputs = [Unknown(index=variables.index(index[o]) + 1, variable=index[o],
                           dependencies=[index[d] for d in deps]) for o, deps in self.outputs.items()]
        cs = CoSimulation(modelIdentifier=self.name, canGetAndSetFMUstate=self.can_roll_back,
                          canHandleVariableCommunicationStepSize=True)
        return ModelDescription(fmiVersion="2.0", modelName=self.name, generationTool="mock",
                                coSimulation=cs, modelVariables=variables, outputs=outputs)


class MockPort:
    def __init__(self, instance: "MockInstance", names: Sequence[str]) -> None:
        for name in names:
            if instance.variable(name).type != "Real":
                raise FmuError(f"instance {instance.name!r}: variable {name!r} is not Real")
        self.instance = instance
        self.names = tuple(names)
        self.values = doubles(len(self.names))

    def read(self):
        self.values[:] = [self.instance.get_value(n) for n in self.names]
        return self.values

    def flush(self) -> None:
        self.instance.set_values(dict(zip(self.names, self.values[:])))


@dataclass
class StepRecord:
    time: float
    step: float
    inputs: dict[str, float]


class MockInstance:
    def __init__(self, name: str, model: MockModel) -> None:
        self.name = name
        self.model = model
        self._description = model.description()
        self._variables = {v.name: v for v in self._description.modelVariables}
        self.values: dict[str, float] = {**model.parameters, **{i: 0.0 for i in model.inputs},
                                         **{o: 0.0 for o in model.outputs}}
        self.steps: list[StepRecord] = []
        #: the lifecycle calls in order; ``set_values`` of parameters is listed with their names
        self.calls: list[str] = []
        self.live_states = 0
        self.closed = False

    @property
    def model_description(self) -> ModelDescription:
        return self._description

    def variable(self, name: str) -> ScalarVariable:
        try:
            return self._variables[name]
        except KeyError:
            raise FmuError(f"instance {self.name!r} ({self.model.name}) has no variable "
                           f"{name!r}{close_matches(name, self._variables)}") from None

    def port(self, names: Sequence[str], texts=None) -> MockPort:
        return MockPort(self, names)

    def instantiate(self) -> None:
        self.calls.append("instantiate")

    def set_values(self, values: Mapping[str, float]) -> None:
        parameters = [n for n in values if self.variable(n).causality == "parameter"]
        if parameters:
            self.calls.append("set_values " + ", ".join(parameters))
        for name, value in values.items():
            self.variable(name)
            self.values[name] = float(value)
            if name in self.model.start_of and not self.steps:
                self.values[self.model.start_of[name]] = float(value)

    def setup(self, start_time: float, stop_time: float | None) -> None:
        self.calls.append("setup")

    def enter_initialization_mode(self) -> None:
        self.calls.append("enter_initialization_mode")

    def exit_initialization_mode(self) -> None:
        self.calls.append("exit_initialization_mode")

    def do_step(self, time: float, step: float) -> None:
        if "exit_initialization_mode" not in self.calls:
            raise FmuError(f"instance {self.name!r}: fmi2DoStep before initialization ended")
        self.steps.append(StepRecord(time, step, {i: self.values[i] for i in self.model.inputs}))
        self.model.advance(self.values, time, step)

    def get_value(self, name: str) -> float:
        self.variable(name)
        if name in self.model.feedthrough:
            return self.model.feedthrough[name](self.values)
        return self.values[name]

    def last_successful_time(self) -> None:
        return None                      # a mock never ends the run

    def get_state(self) -> dict:
        self.live_states += 1
        return {"values": dict(self.values), "steps": len(self.steps)}

    def set_state(self, state: dict) -> None:
        self.values = dict(state["values"])

    def free_state(self, state: dict) -> None:
        self.live_states -= 1

    def close(self) -> None:
        self.closed = True


class MockFactory:
    """Opens a ``MockInstance`` of the model registered under each instance's FMU file name."""

    def __init__(self, models: Sequence[MockModel]) -> None:
        self.models = {f"{m.name}.fmu": m for m in models}
        self.opened: dict[str, MockInstance] = {}
        self.closed = False

    def open(self, spec: InstanceSpec) -> MockInstance:
        model = self.models.get(Path(spec.fmu).name)
        if model is None:
            raise FmuError(f"FMU not found: {spec.fmu}")
        self.opened[spec.name] = MockInstance(spec.name, copy.copy(model))
        return self.opened[spec.name]

    def close(self) -> None:
        self.closed = True


def _integrate(values: dict[str, float], time: float, step: float) -> None:
    values["x"] += values["gain"] * values["u"] * step      # as tests/slaves/integrator_slave.py


#: ``x' = gain * u``, integrated exactly for the held input; ``x`` is a state (no feedthrough)
INTEGRATOR = MockModel("Integrator", inputs=("u",), outputs={"x": ()}, parameters={"gain": 1.0, "x_start": 0.0},
                       advance=_integrate, start_of={"x_start": "x"}, fixed=("x_start",))
#: ``y = k u``: direct feedthrough, no state
GAIN = MockModel("Gain", inputs=("u",), outputs={"y": ("u",)}, parameters={"k": 1.0},
                 advance=lambda values, t, h: None, feedthrough={"y": lambda v: v["k"] * v["u"]})


def oscillator(order: int = 0, p_step: float | None = None, v_step: float | None = None) -> SystemSpec:
    """The harmonic oscillator p' = v, v' = -p split into two integrators: p = cos t, v = -sin t."""
    fmu = Path("Integrator.fmu")
    return SystemSpec(
        (InstanceSpec("p", fmu, {"gain": 1.0, "x_start": 1.0}, p_step),
         InstanceSpec("v", fmu, {"gain": -1.0, "x_start": 0.0}, v_step)),
        (Connection(VariableRef("v", "x"), VariableRef("p", "u"), order),
         Connection(VariableRef("p", "x"), VariableRef("v", "u"), order)), ())


def mock_execution(system: SystemSpec, base: float, algorithm, models: Sequence[MockModel] = (INTEGRATOR, GAIN),
                   **options):
    """An ``Execution`` of ``system`` on mock instances; ``execution._factory.opened`` has them by name."""
    from cosim.master.execution import Execution

    return Execution(system, base, algorithm, instance_factory=MockFactory(models), **options)


def oscillator_error(frame) -> float:
    t = frame["time"].to_numpy()
    return max(np.max(np.abs(frame["p.x"] - np.cos(t))), np.max(np.abs(frame["v.x"] + np.sin(t))))
