"""A scenario: the run's settings, and what it runs (the built-in X-Y setup or a system of its own).

Also the checks a change of the settings must pass again (``with_overrides``,
``with_stage_parameters``: the command line's ``--step``, ``--sgn-epsilon``, ...).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.errors import CosimError, ScenarioError
from cosim.master.algorithms.error_control import StepControl
from cosim.master.system_spec import SystemSpec, VariableRef
from cosim.master.timebase import RESOLUTION, whole_ratio
from cosim.models import stage
from cosim.scenario.limits import Limits, work_problem
from cosim.scenario.reader import Reader
from cosim.scenario.xy_setup import AXES, XYSetup

COUPLINGS = ("jacobi", "gauss-seidel")
MAX_STEPS = 50_000_000
STEP_CONTROL_KEYS = ("rtol", "atol", "min_step", "max_step", "initial_step", "safety")
METRICS_KEYS = ("start",)
#: the wall-clock limit [s] of one FMI call in a supervised run (0: none)
DEFAULT_STEP_TIMEOUT = 60.0


@dataclass(frozen=True)
class Scenario:
    """The run settings of a scenario file, and ``setup``: the built-in X-Y setup or the file's own system."""

    path: Path
    name: str
    description: str
    duration: float
    step: float
    coupling: str
    order: tuple[str, ...] | None
    metrics_start: float
    divergence_limit: float
    setup: XYSetup | SystemSpec
    record: tuple[str, ...] = ()
    step_control: StepControl | None = None
    limits: Limits = Limits()
    #: a sweep case's swept key paths and values
    case_values: dict[str, Any] = field(default_factory=dict)
    #: a Monte Carlo case's number k (from 1; its values are drawn from the seed's k-th child), else None
    sample: int | None = None
    #: every key path of the file -> its (line, column), for errors found once the FMUs are read
    locations: dict[str, tuple[int, int]] = field(default_factory=dict, repr=False, compare=False)
    #: the wall-clock limit [s] of one FMI call when the run is supervised (0: none)
    step_timeout: float = DEFAULT_STEP_TIMEOUT
    #: record only the first communication point at or after each multiple of this [s] (None: every one)
    output_interval: float | None = None
    #: the run's start [s] (a system of its own only): it ends at ``start_time + duration``
    start_time: float = 0.0
    #: the stop time as the file gives it (``stop_time:`` instead of ``duration:``), which ``start_time +
    #: duration`` may miss by a rounding unit; None: the duration was given
    given_stop_time: float | None = None
    #: refuse an FMU whose modelDescription breaks the FMI 2.0 schema (default: run it, with a warning)
    strict_fmus: bool = False
    #: the scenario file's text as it was read: the run manifest records it, and ``cosim rerun`` rebuilds the
    #: scenario from it even when the file has changed since
    source: str | None = field(default=None, repr=False, compare=False)

    @property
    def stop_time(self) -> float:
        return self.given_stop_time if self.given_stop_time is not None else self.start_time + self.duration

    @property
    def recorded_variables(self) -> tuple[VariableRef, ...]:
        """``record:`` as references (the loader checked each is 'instance.variable')."""
        return tuple(VariableRef(*name.split(".", 1)) for name in self.record)

    @property
    def own_system(self) -> SystemSpec | None:
        """The file's own system (``system:``), or None for the built-in X-Y system."""
        return self.setup if isinstance(self.setup, SystemSpec) else None

    @property
    def xy(self) -> XYSetup:
        """The built-in X-Y setup; an error for a scenario with a system of its own."""
        if not isinstance(self.setup, XYSetup):
            raise CosimError(f"{self.path}: this needs the built-in X-Y system; the scenario has its own "
                             f"(system:)")
        return self.setup

    def work_problem(self) -> tuple[str, str] | None:
        """What in the scenario asks for more work than its limits allow, as (key, message), or None."""
        return work_problem(self.setup, self.duration, self.step, self.step_control is None, self.limits,
                            self.start_time)

    def with_xy(self, **changes: Any) -> "Scenario":
        """The scenario with settings of its X-Y setup replaced."""
        return dataclasses.replace(self, setup=dataclasses.replace(self.xy, **changes))


def read_step_control(r: Reader, step: float, duration: float, instance_steps: dict) -> StepControl:
    """The error control settings, checked against the run they control."""
    if instance_steps:
        r.fail("error-controlled steps need one communication step for all instances; remove instance_steps "
               "or step_control")
    r.check_keys(STEP_CONTROL_KEYS)
    values = {"rtol": r.number("rtol", positive=True), "atol": r.number("atol", positive=True),
              "min_step": r.number("min_step", step, positive=True),
              "max_step": r.number("max_step", positive=True),
              "safety": r.number("safety", 0.9, positive=True)}
    if r.has("initial_step"):
        values["initial_step"] = r.number("initial_step", positive=True)
    try:
        control = StepControl(**values)
    except ValueError as exc:
        r.fail(str(exc))
    if whole_ratio(duration, control.min_step) is None:
        r.fail(f"the duration {duration:g} s must be a whole number of min_step {control.min_step:g} s")
    return control


def timing_problem(duration: float, step: float) -> tuple[str, str] | None:
    """What is wrong with a duration and communication step, as (key, message), or None.  A duration that is not a
    whole number of steps is none: the run ends with a shorter step (``master/stepping.py``)."""
    if not (math.isfinite(duration) and duration > 0.0):
        return "duration", f"expected a finite number > 0, found {duration!r}"
    if not (math.isfinite(step) and step > 0.0):
        return "step", f"expected a finite number > 0, found {step!r}"
    if step < RESOLUTION:
        return "step", f"{step:g} s is below the time resolution of {RESOLUTION:g} s"
    if step > duration:
        return "step", f"the communication step {step:g} s is longer than the duration {duration:g} s"
    steps = duration / step
    if steps > MAX_STEPS:
        return "step", f"duration / step = {steps:.3g} steps; at most {MAX_STEPS:.0e} are allowed"
    return None


def output_interval_problem(interval: float, duration: float, step: float) -> str | None:
    """What is wrong with an ``output_interval`` for this duration and step, or None."""
    if interval < step or whole_ratio(interval, step) is None:
        return f"expected a whole number of communication steps ({step:g} s), found {interval:g} s"
    if whole_ratio(duration, interval) is None:
        return f"the duration {duration:g} s must be a whole number of output intervals of {interval:g} s"
    return None


def _output_problem(scenario: Scenario) -> tuple[str, str] | None:
    if scenario.output_interval is None:
        return None
    message = output_interval_problem(scenario.output_interval, scenario.duration, scenario.step)
    return ("output_interval", message) if message else None


def with_overrides(scenario: Scenario, **overrides: Any) -> Scenario:
    """The scenario with top-level settings replaced (None: keep), checked like the file."""
    given = {k: v for k, v in overrides.items() if v is not None}
    if "duration" in given:
        given["given_stop_time"] = None               # a new duration: the run ends at start + duration
    changed = dataclasses.replace(scenario, **given)
    problem = timing_problem(changed.duration, changed.step) or _output_problem(changed) or changed.work_problem()
    if problem:
        raise ScenarioError(f"{scenario.path} (with command-line overrides)", problem[0], problem[1])
    return changed


def with_stage_parameters(scenario: Scenario, values: dict[str, float]) -> Scenario:
    """The scenario with stage FMU parameters (by FMI name, e.g. ``x.sgn_epsilon``) replaced."""
    params = {**scenario.xy.stage_parameters, **values}
    for axis in AXES:
        try:
            stage.axis_parameters(params, axis)
        except ValueError as exc:
            raise ScenarioError(f"{scenario.path} (with command-line overrides)", f"stage.{axis}", str(exc)) from None
    return scenario.with_xy(stage_parameters=params)
