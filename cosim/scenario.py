"""Scenario files (YAML): what to simulate, read into a validated ``Scenario``.

Every error names the file, the key path, the value found and what was
expected; unknown keys get the closest valid key.  YAML is read with the safe
loader (no Python objects) and duplicate keys are refused.  The format is
documented in the README ("Scenario files").
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import ScenarioError
from .history import APPROXIMATIONS
from .models import adaptive_fuzzy, integrators, stage
from .models.signals import Constant, Signal, Sinusoid, Step, circle, cosine
from .step_control import StepControl

AXES = ("x", "y")
COUPLINGS = ("jacobi", "gauss-seidel")
INTEGRATORS = {"euler": integrators.EULER, "heun": integrators.HEUN, "rk4": integrators.RK4}
FUZZY_INPUTS = {name: code for code, name in adaptive_fuzzy.FUZZY_INPUT_NAMES.items()}
STAGE_AXIS_KEYS = stage.PARAMETER_NAMES + ("position_start", "velocity_start")
CONTROLLER_KEYS = ("k1", "k2", "r", "q11", "q12", "q22", "fuzzy_inputs", "theta_start")
MAX_STEPS = 50_000_000


@dataclass(frozen=True)
class Scenario:
    path: Path
    name: str
    description: str
    duration: float
    step: float
    coupling: str
    order: tuple[str, ...] | None
    stage_parameters: dict[str, float | int]
    controller_parameters: dict[str, dict[str, float | int]]
    references: dict[str, Signal]
    disturbances: dict[str, Signal]
    metrics_start: float
    divergence_limit: float
    fmu_dir: Path | None
    record: tuple[str, ...] = field(default=())
    #: instance name -> its own communication step [s] (multi-rate); absent: the base ``step``
    instance_steps: dict[str, float] = field(default_factory=dict)
    #: connection target ('instance.variable') or 'default' -> approximation kind (zoh, linear, quadratic)
    approximation: dict[str, str] = field(default_factory=lambda: {"default": "zoh"})
    step_control: "StepControl | None" = None


class _Reader:
    """Typed access to one mapping of the file, with errors that name the key path."""

    def __init__(self, file: str, data: Any, path: str) -> None:
        self.file, self.path = file, path
        if not isinstance(data, dict):
            self.fail(f"expected a mapping, found {_describe(data)}")
        self.data = data

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def fail(self, message: str, name: str | None = None) -> None:
        raise ScenarioError(self.file, self.key(name) if name else self.path, message)

    def check_keys(self, allowed: tuple[str, ...] | list[str]) -> None:
        for k in self.data:
            if not isinstance(k, str):
                self.fail(f"keys must be strings, found {_describe(k)}")
            if k not in allowed:
                close = difflib.get_close_matches(k, allowed, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else f"; valid keys: {', '.join(allowed)}"
                self.fail(f"unknown key{hint}", k)

    def has(self, name: str) -> bool:
        return name in self.data

    def number(self, name: str, default: float | None = None, *, positive: bool = False,
               minimum: float | None = None) -> float:
        if name not in self.data:
            if default is None:
                self.fail("required key is missing (expected a number)", name)
            return default
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(f"expected a number, found {_describe(value)}", name)
        value = float(value)
        if not math.isfinite(value):
            self.fail(f"expected a finite number, found {value}", name)
        if positive and value <= 0.0:
            self.fail(f"expected a number > 0, found {value:g}", name)
        if minimum is not None and value < minimum:
            self.fail(f"expected a number >= {minimum:g}, found {value:g}", name)
        return value

    def string(self, name: str, choices: tuple[str, ...], default: str | None = None) -> str:
        if name not in self.data:
            if default is None:
                self.fail(f"required key is missing (expected one of {', '.join(choices)})", name)
            return default
        value = self.data[name]
        if value not in choices:
            self.fail(f"expected one of {', '.join(choices)}, found {_describe(value)}", name)
        return value

    def text(self, name: str, default: str = "") -> str:
        value = self.data.get(name, default)
        if not isinstance(value, str):
            self.fail(f"expected a string, found {_describe(value)}", name)
        return value

    def child(self, name: str) -> "_Reader":
        return _Reader(self.file, self.data.get(name, {}), self.key(name))


def _describe(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    kind = {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", dict: "a mapping"}.get(type(value), type(value).__name__)
    text = repr(value)
    return f"{kind} {text[:60] + '...' if len(text) > 60 else text}"


class _UniqueKeyLoader(yaml.SafeLoader):
    """Safe loading that refuses duplicate keys."""


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: set = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
# YAML 1.1 (PyYAML) reads 1e-3 as a string: it wants a dot (1.0e-3).  Numbers as people write them are floats.
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def _read_yaml(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(str(path), "", "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "", f"cannot read the file: {exc}") from None
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ScenarioError(str(path), "", f"{where}invalid YAML: {problem}") from None


SIGNAL_KINDS = ("constant", "step", "sine", "cosine")


def _signal(r: _Reader) -> Signal:
    kind = r.string("kind", SIGNAL_KINDS)
    if kind == "constant":
        r.check_keys(["kind", "value"])
        return Constant(r.number("value"))
    if kind == "step":
        r.check_keys(["kind", "time", "before", "after"])
        return Step(r.number("time", minimum=0.0), r.number("before", 0.0), r.number("after"))
    r.check_keys(["kind", "amplitude", "angular_frequency", "phase", "offset"])
    make = Sinusoid if kind == "sine" else cosine
    return make(r.number("amplitude"), r.number("angular_frequency"), r.number("phase", 0.0), r.number("offset", 0.0))


def _axis_blocks(r: _Reader, keys: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """Keys at the section level apply to both axes; ``x:``/``y:`` override per axis."""
    common = {k: r.data[k] for k in keys if k in r.data}
    blocks = {}
    for axis in AXES:
        sub = r.child(axis)
        sub.check_keys(list(keys))
        blocks[axis] = {**common, **sub.data}
    return blocks


def _stage_parameters(r: _Reader) -> dict[str, float | int]:
    r.check_keys(["integrator", "max_internal_step", *STAGE_AXIS_KEYS, *AXES])
    params: dict[str, float | int] = {
        "integrator": INTEGRATORS[r.string("integrator", tuple(INTEGRATORS), "rk4")],
        "max_internal_step": r.number("max_internal_step", 1e-4, positive=True),
    }
    for axis, block in _axis_blocks(r, STAGE_AXIS_KEYS).items():
        sub = _Reader(r.file, block, r.key(axis))
        for name in STAGE_AXIS_KEYS:
            if sub.has(name):
                params[f"{axis}.{name}"] = sub.number(name)
        defaults = stage.X_AXIS if axis == "x" else stage.Y_AXIS
        try:
            defaults.with_values(**{n: params.get(f"{axis}.{n}", getattr(defaults, n)) for n in stage.PARAMETER_NAMES})
        except ValueError as exc:
            sub.fail(str(exc))
    return params


def _controller_parameters(r: _Reader) -> dict[str, dict[str, float | int]]:
    r.check_keys([*CONTROLLER_KEYS, *AXES])
    result = {}
    for axis, block in _axis_blocks(r, CONTROLLER_KEYS).items():
        sub = _Reader(r.file, block, r.key(axis))
        params: dict[str, float | int] = {n: sub.number(n) for n in ("k1", "k2", "r", "q11", "q12", "q22") if sub.has(n)}
        params["fuzzy_inputs"] = FUZZY_INPUTS[sub.string("fuzzy_inputs", tuple(FUZZY_INPUTS), "state")]
        try:
            adaptive_fuzzy.AdaptiveFuzzyLaw(adaptive_fuzzy.AdaptiveFuzzyParameters(**params))
        except ValueError as exc:
            sub.fail(str(exc))
        theta = sub.number("theta_start", 0.0)
        params.update({f"theta[{i + 1}]": theta for i in range(36)})
        result[axis] = params
    return result


def _references(r: _Reader, file: str) -> dict[str, Signal]:
    contour = r.child("contour") if r.has("contour") else None
    refs = r.child("references") if r.has("references") else None
    if (contour is None) == (refs is None):
        raise ScenarioError(file, "references", "give either 'references' (one signal per axis) or 'contour', "
                                                "not both and not neither")
    if contour is not None:
        contour.check_keys(["kind", "radius", "angular_speed", "angle_step", "sample_time", "phase", "centre"])
        contour.string("kind", ("circle",))
        if contour.has("angular_speed") == contour.has("angle_step"):
            contour.fail("give either 'angular_speed' [rad/s] or 'angle_step' with 'sample_time'")
        omega = (contour.number("angular_speed") if contour.has("angular_speed")
                 else contour.number("angle_step") / contour.number("sample_time", positive=True))
        centre = contour.data.get("centre", [0.0, 0.0])
        if (not isinstance(centre, list) or len(centre) != 2
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in centre)):
            contour.fail(f"expected a list of two finite numbers [X, Y], found {_describe(centre)}", "centre")
        x, y = circle(contour.number("radius", positive=True), omega, contour.number("phase", 0.0),
                      (float(centre[0]), float(centre[1])))
        return {"x": x, "y": y}
    refs.check_keys(list(AXES))
    for axis in AXES:
        if not refs.has(axis):
            refs.fail("required key is missing (expected a signal mapping with 'kind')", axis)
    return {axis: _signal(refs.child(axis)) for axis in AXES}


def _instance_steps(r: _Reader, step: float) -> dict[str, float]:
    result = {}
    for name in r.data:
        if not isinstance(name, str):
            r.fail(f"keys must be instance names, found {_describe(name)}")
        value = r.number(name, positive=True)
        ratio = value / step
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            r.fail(f"{value:g} s is not a whole multiple of the base step {step:g} s (ratio {ratio:.9g}); "
                   f"multi-rate steps must be integer multiples", name)
        result[name] = value
    return result


def _approximation(file: str, data: Any, path: str) -> dict[str, str]:
    kinds = tuple(APPROXIMATIONS)
    if isinstance(data, str) or data is None:
        r = _Reader(file, {"approximation": data if data is not None else "zoh"}, "")
        return {"default": r.string("approximation", kinds)}
    r = _Reader(file, data, path)
    result = {"default": "zoh"}
    for key in r.data:
        if not isinstance(key, str) or (key != "default" and "." not in key):
            r.fail(f"keys must be 'default' or a connection target 'instance.variable', found {_describe(key)}")
        result[key] = r.string(key, kinds)
    return result


def _step_control(r: _Reader, step: float) -> StepControl:
    r.check_keys(["rtol", "atol", "min_step", "max_step", "initial_step", "safety"])
    values = {"rtol": r.number("rtol", positive=True), "atol": r.number("atol", positive=True),
              "min_step": r.number("min_step", step, positive=True),
              "max_step": r.number("max_step", positive=True),
              "safety": r.number("safety", 0.9, positive=True)}
    if r.has("initial_step"):
        values["initial_step"] = r.number("initial_step", positive=True)
    try:
        return StepControl(**values)
    except ValueError as exc:
        r.fail(str(exc))


def timing_problem(duration: float, step: float) -> tuple[str, str] | None:
    """What is wrong with a duration and communication step, as (key, message), or None."""
    if not (math.isfinite(step) and step > 0.0):
        return "step", f"expected a finite number > 0, found {step!r}"
    if step > duration:
        return "step", f"the communication step {step:g} s is longer than the duration {duration:g} s"
    steps = duration / step
    if steps > MAX_STEPS:
        return "step", f"duration / step = {steps:.3g} steps; at most {MAX_STEPS:.0e} are allowed"
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        return "duration", f"the duration {duration:g} s must be a whole number of steps of {step:g} s"
    return None


def with_overrides(scenario: Scenario, **overrides: Any) -> Scenario:
    """The scenario with top-level settings replaced (None: keep), checked like the file."""
    changed = dataclasses.replace(scenario, **{k: v for k, v in overrides.items() if v is not None})
    problem = timing_problem(changed.duration, changed.step)
    if problem:
        raise ScenarioError(f"{scenario.path} (with command-line overrides)", problem[0], problem[1])
    return changed


def with_stage_parameters(scenario: Scenario, values: dict[str, float]) -> Scenario:
    """The scenario with stage FMU parameters (by FMI name, e.g. ``x.sgn_epsilon``) replaced."""
    params = {**scenario.stage_parameters, **values}
    for axis, defaults in (("x", stage.X_AXIS), ("y", stage.Y_AXIS)):
        try:
            defaults.with_values(**{n: params.get(f"{axis}.{n}", getattr(defaults, n)) for n in stage.PARAMETER_NAMES})
        except ValueError as exc:
            raise ScenarioError(f"{scenario.path} (with command-line overrides)", f"stage.{axis}", str(exc)) from None
    return dataclasses.replace(scenario, stage_parameters=params)


def load_scenario(path: str | Path) -> Scenario:
    path = Path(path)
    file = str(path)
    data = _read_yaml(path)
    r = _Reader(file, data, "")
    r.check_keys(["name", "description", "duration", "step", "coupling", "order", "stage", "controller",
                  "references", "contour", "disturbances", "metrics", "divergence_limit", "fmu_dir", "record",
                  "instance_steps", "approximation", "step_control"])
    duration = r.number("duration", positive=True)
    step = r.number("step", positive=True)
    problem = timing_problem(duration, step)
    if problem:
        r.fail(problem[1], problem[0])
    order = r.data.get("order")
    if order is not None and (not isinstance(order, list) or not all(isinstance(o, str) for o in order)):
        r.fail(f"expected a list of instance names, found {_describe(order)}", "order")
    disturbances = r.child("disturbances")
    disturbances.check_keys(list(AXES))
    metrics = r.child("metrics")
    metrics.check_keys(["start"])
    record = r.data.get("record", [])
    if not isinstance(record, list) or not all(isinstance(v, str) and "." in v for v in record):
        r.fail(f"expected a list of 'instance.variable' names, found {_describe(record)}", "record")
    fmu_dir = r.data.get("fmu_dir")
    if fmu_dir is not None and not isinstance(fmu_dir, str):
        r.fail(f"expected a path (string), found {_describe(fmu_dir)}", "fmu_dir")
    return Scenario(
        path=path,
        name=r.text("name", path.stem),
        description=r.text("description"),
        duration=duration,
        step=step,
        coupling=r.string("coupling", COUPLINGS, "gauss-seidel"),
        order=tuple(order) if order else None,
        stage_parameters=_stage_parameters(r.child("stage")),
        controller_parameters=_controller_parameters(r.child("controller")),
        references=_references(r, file),
        disturbances={axis: _signal(disturbances.child(axis)) if disturbances.has(axis) else Constant(0.0)
                      for axis in AXES},
        metrics_start=metrics.number("start", 0.0, minimum=0.0),
        divergence_limit=r.number("divergence_limit", 1e6, positive=True),
        fmu_dir=(path.parent / fmu_dir) if fmu_dir else None,
        record=tuple(record),
        instance_steps=_instance_steps(r.child("instance_steps"), step),
        approximation=_approximation(file, r.data.get("approximation"), "approximation"),
        step_control=_step_control(r.child("step_control"), step) if r.has("step_control") else None,
    )
