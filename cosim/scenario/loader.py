"""Scenario files (YAML): what to simulate, read into a validated ``Scenario``.

Every error names the file, the key path, the value found and what was
expected; unknown keys get the closest valid key.  YAML is read with the safe
loader (no Python objects) and duplicate keys are refused.  The format is
documented in the README ("Scenario files").
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from cosim.errors import ScenarioError
from cosim.master.algorithms.step_control import StepControl
from cosim.master.history import APPROXIMATIONS
from cosim.master.system import SystemSpec
from cosim.master.timebase import RESOLUTION, whole_ratio
from cosim.models import adaptive_fuzzy, integrators, pid, stage
from cosim.models.signals import (
    Chirp,
    Constant,
    Noise,
    Product,
    Ramp,
    Signal,
    Sinusoid,
    Square,
    Step,
    Sum,
    Table,
    Triangle,
    circle,
    cosine,
)
from cosim.scenario.files import case_file, scenario_file
from cosim.scenario.system_section import read_system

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
    #: instance name -> FMI variable name -> value, applied after the built-in settings
    parameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: stage parameter (FMI name, e.g. ``x.Fc``) -> the signal it follows during the run
    stage_signals: dict[str, Signal] = field(default_factory=dict)
    #: which controller FMU each axis gets: a key of CONTROLLER_KINDS
    controller_kind: str = "adaptive_fuzzy"
    #: axis -> a signal added to the position its controller measures
    measurement_noise: dict[str, Signal] = field(default_factory=dict)
    #: the scenario's own system (``system:``) instead of the built-in X-Y stage with two controllers
    custom_system: "SystemSpec | None" = None
    #: a sweep case's swept key paths and values
    case_values: dict[str, Any] = field(default_factory=dict)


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


Positions = dict[str, tuple[int, int]]


def _positions(node: yaml.Node | None, path: str = "", into: Positions | None = None) -> Positions:
    """Key path (``references.x.terms[1].kind``) -> (line, column) of its key in the file, 1-based."""
    into = {} if into is None else into
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            key = f"{path}.{key_node.value}" if path else str(key_node.value)
            into[key] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            _positions(value_node, key, into)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            key = f"{path}[{i}]"
            into[key] = (item.start_mark.line + 1, item.start_mark.column + 1)
            _positions(item, key, into)
    return into


def _locate(error: ScenarioError, positions: Positions) -> ScenarioError:
    """The error with the line and column of its key, or of the nearest enclosing key the file has."""
    key = error.key
    while key:
        if key in positions:
            return error.located(*positions[key])
        key = key.rsplit(".", 1)[0] if "." in key else key.split("[", 1)[0] if "[" in key else ""
    return error


def _read_yaml(path: Path) -> tuple[Any, Positions]:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(str(path), "", "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "", f"cannot read the file: {exc}") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
        return data, _positions(yaml.compose(text, Loader=_UniqueKeyLoader))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ScenarioError(str(path), "", f"{where}invalid YAML: {problem}") from None


#: The keys each signal kind takes (``kind`` included): the readers and the JSON Schema use them.
SIGNAL_KEYS: dict[str, tuple[str, ...]] = {
    "constant": ("kind", "value"),
    "step": ("kind", "time", "before", "after"),
    "ramp": ("kind", "slope", "start_time", "initial"),
    "sine": ("kind", "amplitude", "angular_frequency", "phase", "offset"),
    "cosine": ("kind", "amplitude", "angular_frequency", "phase", "offset"),
    "square": ("kind", "amplitude", "period", "duty", "offset", "delay"),
    "triangle": ("kind", "amplitude", "period", "offset", "delay"),
    "chirp": ("kind", "amplitude", "f0", "f1", "sweep_time", "phase", "offset"),
    "points": ("kind", "points", "interpolation"),
    "table": ("kind", "file", "column", "interpolation"),
    "noise": ("kind", "std", "sample_time", "seed", "mean"),
    "sum": ("kind", "terms"),
    "product": ("kind", "factors"),
}
SIGNAL_KINDS = tuple(SIGNAL_KEYS)
CONTOUR_KEYS = ("kind", "radius", "angular_speed", "angle_step", "sample_time", "phase", "centre")
STEP_CONTROL_KEYS = ("rtol", "atol", "min_step", "max_step", "initial_step", "safety")
METRICS_KEYS = ("start",)
STAGE_KEYS = ("integrator", "max_internal_step", *STAGE_AXIS_KEYS)
MAX_TABLE_ROWS = 10_000_000


def _signal(r: _Reader) -> Signal:
    kind = r.string("kind", SIGNAL_KINDS)
    try:
        return _SIGNALS[kind](r)
    except ValueError as exc:          # the signal's own checks (a table's times, ...)
        r.fail(str(exc))


def _constant(r: _Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["constant"])
    return Constant(r.number("value"))


def _step(r: _Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["step"])
    return Step(r.number("time", minimum=0.0), r.number("before", 0.0), r.number("after"))


def _ramp(r: _Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["ramp"])
    return Ramp(r.number("slope"), r.number("start_time", 0.0, minimum=0.0), r.number("initial", 0.0))


def _sinusoid(r: _Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["sine"])
    make = Sinusoid if r.data["kind"] == "sine" else cosine
    return make(r.number("amplitude"), r.number("angular_frequency"), r.number("phase", 0.0), r.number("offset", 0.0))


def _square(r: _Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["square"])
    duty = r.number("duty", 0.5, positive=True)
    if duty >= 1.0:
        r.fail(f"expected a number between 0 and 1, found {duty:g}", "duty")
    return Square(r.number("amplitude"), r.number("period", positive=True), duty, r.number("offset", 0.0),
                  r.number("delay", 0.0))


def _triangle(r: _Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["triangle"])
    return Triangle(r.number("amplitude"), r.number("period", positive=True), r.number("offset", 0.0),
                    r.number("delay", 0.0))


def _chirp(r: _Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["chirp"])
    return Chirp(r.number("amplitude"), r.number("f0", minimum=0.0), r.number("f1", minimum=0.0),
                 r.number("sweep_time", positive=True), r.number("phase", 0.0), r.number("offset", 0.0))


def _points(r: _Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["points"])
    points = r.data.get("points")
    if (not isinstance(points, list) or not points or not all(
            isinstance(p, list) and len(p) == 2 and all(_is_number(v) for v in p) for p in points)):
        r.fail(f"expected a list of [time, value] pairs of numbers, found {_describe(points)}", "points")
    return Table(tuple(float(p[0]) for p in points), tuple(float(p[1]) for p in points),
                 r.string("interpolation", ("linear", "previous"), "linear"))


def _table(r: _Reader) -> Signal:
    """A column of a CSV file (path relative to the scenario file): a ``time`` column and value columns."""
    r.check_keys(SIGNAL_KEYS["table"])
    name = r.text("file")
    if not name:
        r.fail("required key is missing (expected the path of a CSV file)", "file")
    path = scenario_file(r.file).parent / name
    column = r.text("column")
    if not column:
        r.fail("required key is missing (expected a column name of the CSV file)", "column")
    try:
        frame = pd.read_csv(path, nrows=MAX_TABLE_ROWS + 1)
    except FileNotFoundError:
        r.fail(f"CSV file {path} not found", "file")
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        r.fail(f"cannot read CSV file {path}: {exc}", "file")
    if len(frame) > MAX_TABLE_ROWS:
        r.fail(f"{path} has more than {MAX_TABLE_ROWS} rows", "file")
    for needed in ("time", column):
        if needed not in frame.columns:
            r.fail(f"{path} has no column {needed!r} (columns: {', '.join(map(str, frame.columns))})",
                   "column" if needed == column else "file")
    try:
        times = pd.to_numeric(frame["time"]).astype(float)
        values = pd.to_numeric(frame[column]).astype(float)
    except (ValueError, TypeError) as exc:
        r.fail(f"{path}: columns 'time' and {column!r} must hold numbers: {exc}", "file")
    try:
        return Table(tuple(times), tuple(values), r.string("interpolation", ("linear", "previous"), "linear"))
    except ValueError as exc:
        r.fail(f"{path}: {exc}", "file")


def _noise(r: _Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["noise"])
    seed = r.data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        r.fail(f"expected a whole number >= 0, found {_describe(seed)}", "seed")
    return Noise(r.number("std", minimum=0.0), r.number("sample_time", positive=True), seed, r.number("mean", 0.0))


def _combination(r: _Reader) -> Signal:
    key = "terms" if r.data["kind"] == "sum" else "factors"
    r.check_keys(SIGNAL_KEYS[r.data["kind"]])
    parts = r.data.get(key)
    if not isinstance(parts, list) or not parts:
        r.fail(f"expected a list of signal mappings, found {_describe(parts)}", key)
    signals = tuple(_signal(_Reader(r.file, part, f"{r.key(key)}[{i}]")) for i, part in enumerate(parts))
    return Sum(signals) if key == "terms" else Product(signals)


_SIGNALS = {"constant": _constant, "step": _step, "ramp": _ramp, "sine": _sinusoid, "cosine": _sinusoid,
            "square": _square, "triangle": _triangle, "chirp": _chirp, "points": _points, "table": _table,
            "noise": _noise, "sum": _combination, "product": _combination}


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _axis_blocks(r: _Reader, keys: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """Keys at the section level apply to both axes; ``x:``/``y:`` override per axis."""
    common = {k: r.data[k] for k in keys if k in r.data}
    blocks = {}
    for axis in AXES:
        sub = r.child(axis)
        sub.check_keys(list(keys))
        blocks[axis] = {**common, **sub.data}
    return blocks


#: Stage parameters a scenario may vary along a signal ("all the parameters in (2) are time-varying").
TIME_VARYING = ("Kt", "J", "B", "Fc", "Fs", "vs", "Kv")


def _stage_parameters(r: _Reader, signals: dict[str, Signal]) -> dict[str, float | int]:
    """The stage's parameter values; signals for time-varying ones go into ``signals``."""
    r.check_keys([*STAGE_KEYS, *AXES])
    params: dict[str, float | int] = {
        "integrator": INTEGRATORS[r.string("integrator", tuple(INTEGRATORS), "rk4")],
        "max_internal_step": r.number("max_internal_step", 1e-4, positive=True),
    }
    for axis, block in _axis_blocks(r, STAGE_AXIS_KEYS).items():
        sub = _Reader(r.file, block, r.key(axis))
        for name in STAGE_AXIS_KEYS:
            if not sub.has(name):
                continue
            if isinstance(sub.data[name], dict) and name in TIME_VARYING:
                signal = _signal(sub.child(name))
                signals[f"{axis}.{name}"] = signal
                params[f"{axis}.{name}"] = signal.value(0.0)     # its start value, checked like a number
            elif isinstance(sub.data[name], dict):
                sub.fail(f"only {', '.join(TIME_VARYING)} can follow a signal; expected a number", name)
            else:
                params[f"{axis}.{name}"] = sub.number(name)
        try:
            stage.axis_parameters(params, axis)
        except ValueError as exc:
            sub.fail(str(exc))
    return params


#: controller kind -> (its FMU's model name, its keys in the ``controller`` section)
CONTROLLER_KINDS = {
    "adaptive_fuzzy": ("AdaptiveFuzzyController", CONTROLLER_KEYS),
    "pid": ("PidController", ("kp", "ki", "kd", "integral_start")),
}


def controller_kind(r: _Reader) -> str:
    return r.string("kind", tuple(CONTROLLER_KINDS), "adaptive_fuzzy")


def _controller_parameters(r: _Reader) -> dict[str, dict[str, float | int]]:
    kind = controller_kind(r)
    keys = CONTROLLER_KINDS[kind][1]
    r.check_keys(["kind", *keys, *AXES])
    result = {}
    for axis, block in _axis_blocks(r, keys).items():
        sub = _Reader(r.file, block, r.key(axis))
        result[axis] = (_adaptive_fuzzy_parameters if kind == "adaptive_fuzzy" else _pid_parameters)(sub)
    return result


def _adaptive_fuzzy_parameters(sub: _Reader) -> dict[str, float | int]:
    params: dict[str, float | int] = {n: sub.number(n) for n in ("k1", "k2", "r", "q11", "q12", "q22") if sub.has(n)}
    params["fuzzy_inputs"] = FUZZY_INPUTS[sub.string("fuzzy_inputs", tuple(FUZZY_INPUTS), "state")]
    try:
        adaptive_fuzzy.AdaptiveFuzzyLaw(adaptive_fuzzy.AdaptiveFuzzyParameters(**params))
    except ValueError as exc:
        sub.fail(str(exc))
    theta = sub.number("theta_start", 0.0)
    params.update({f"theta[{i + 1}]": theta for i in range(36)})
    return params


def _pid_parameters(sub: _Reader) -> dict[str, float | int]:
    params: dict[str, float | int] = {n: sub.number(n) for n in ("kp", "ki", "kd") if sub.has(n)}
    try:
        pid.PidParameters(**params)
    except ValueError as exc:
        sub.fail(str(exc))
    params["integral"] = sub.number("integral_start", 0.0)
    return params


def _references(r: _Reader, file: str) -> dict[str, Signal]:
    contour = r.child("contour") if r.has("contour") else None
    refs = r.child("references") if r.has("references") else None
    if (contour is None) == (refs is None):
        raise ScenarioError(file, "references", "give either 'references' (one signal per axis) or 'contour', "
                                                "not both and not neither")
    if contour is not None:
        contour.check_keys(CONTOUR_KEYS)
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
        if whole_ratio(value, step) is None:
            r.fail(f"{value:g} s is not a whole multiple of the base step {step:g} s (ratio {value / step:.9g}); "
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


def _parameters(r: _Reader) -> dict[str, dict[str, Any]]:
    result = {}
    for instance in r.data:
        if not isinstance(instance, str):
            r.fail(f"keys must be instance names, found {_describe(instance)}")
        values = r.child(instance)
        for name, value in values.data.items():
            if not isinstance(name, str):
                values.fail(f"keys must be FMI variable names, found {_describe(name)}")
            if not isinstance(value, (bool, int, float, str)):
                values.fail(f"expected a number, true/false or text, found {_describe(value)}", name)
        result[instance] = dict(values.data)
    return result


def _step_control(r: _Reader, step: float, duration: float, instance_steps: dict) -> StepControl:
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


def _custom_scenario(r: _Reader, path: Path, duration: float, step: float, order, metrics: _Reader,
                     record: list) -> Scenario:
    for key in BUILT_IN_KEYS:
        if r.has(key):
            r.fail("belongs to the built-in X-Y system; with 'system:' give instances, connections and sources "
                   "there", key)
    system = read_system(r.child("system"), _signal, _describe)
    return Scenario(
        path=path, name=r.text("name", path.stem), description=r.text("description"), duration=duration, step=step,
        coupling=r.string("coupling", COUPLINGS, "gauss-seidel"), order=tuple(order) if order else None,
        stage_parameters={}, controller_parameters={}, references={}, disturbances={},
        metrics_start=metrics.number("start", 0.0, minimum=0.0),
        divergence_limit=r.number("divergence_limit", 1e6, positive=True), fmu_dir=None, record=tuple(record),
        step_control=_step_control(r.child("step_control"), step, duration,
                                   {i.name: i.step for i in system.instances if i.step})
        if r.has("step_control") else None,
        approximation={"default": "zoh"}, custom_system=system)


def _axis_signals(r: _Reader) -> dict[str, Signal]:
    r.check_keys(list(AXES))
    return {axis: _signal(r.child(axis)) for axis in AXES if r.has(axis)}


def timing_problem(duration: float, step: float) -> tuple[str, str] | None:
    """What is wrong with a duration and communication step, as (key, message), or None."""
    if not (math.isfinite(step) and step > 0.0):
        return "step", f"expected a finite number > 0, found {step!r}"
    if step < RESOLUTION:
        return "step", f"{step:g} s is below the time resolution of {RESOLUTION:g} s"
    if step > duration:
        return "step", f"the communication step {step:g} s is longer than the duration {duration:g} s"
    steps = duration / step
    if steps > MAX_STEPS:
        return "step", f"duration / step = {steps:.3g} steps; at most {MAX_STEPS:.0e} are allowed"
    if whole_ratio(duration, step) is None:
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
    for axis in AXES:
        try:
            stage.axis_parameters(params, axis)
        except ValueError as exc:
            raise ScenarioError(f"{scenario.path} (with command-line overrides)", f"stage.{axis}", str(exc)) from None
    return dataclasses.replace(scenario, stage_parameters=params)


TOP_KEYS = ("name", "description", "duration", "step", "coupling", "order", "stage", "controller", "references",
            "contour", "disturbances", "metrics", "divergence_limit", "fmu_dir", "record", "instance_steps",
            "approximation", "step_control", "parameters", "measurement_noise", "system")
#: the built-in system's sections, which a scenario with its own ``system`` does not have
BUILT_IN_KEYS = ("stage", "controller", "references", "contour", "disturbances", "instance_steps", "approximation",
                 "parameters", "measurement_noise")
MAX_CASES = 10_000


def load_scenario(path: str | Path) -> Scenario:
    """One scenario; a file with a ``sweep`` is refused here: ``load_cases`` expands it."""
    path = Path(path)
    data, positions = _read_yaml(path)
    try:
        if isinstance(data, dict) and "sweep" in data:
            raise ScenarioError(str(path), "sweep", "this file is a sweep of several cases; load it with "
                                                    "load_cases (`cosim run` does)")
        return _scenario(data, path)
    except ScenarioError as exc:
        raise _locate(exc, positions) from None


def load_cases(path: str | Path) -> list[Scenario]:
    """The scenario, or the cases of its ``sweep``: every combination of the listed values.

    ``sweep`` maps dotted key paths of the file (``step``, ``controller.k1``,
    ``disturbances.x.value``) to lists of values.  Each case is the file with
    those values in place, checked like any scenario, and named
    ``<name>[key=value,...]``.
    """
    path = Path(path)
    data, positions = _read_yaml(path)
    try:
        return _cases(data, path)
    except ScenarioError as exc:
        raise _locate(exc, positions) from None


def _cases(data: Any, path: Path) -> list[Scenario]:
    if not (isinstance(data, dict) and "sweep" in data):
        return [_scenario(data, path)]
    sweep = _Reader(str(path), data["sweep"], "sweep")
    if not sweep.data:
        sweep.fail("expected at least one 'key.path: [values]' entry")
    keys, lists = [], []
    for key, values in sweep.data.items():
        if not isinstance(key, str) or key.split(".")[0] not in TOP_KEYS or key.split(".")[0] in ("sweep", "name"):
            sweep.fail(f"expected a dotted key path of the scenario (such as step or controller.k1), found {_describe(key)}")
        if not isinstance(values, list) or not values:
            sweep.fail(f"expected a non-empty list of values, found {_describe(values)}", key)
        keys.append(key)
        lists.append(values)
    count = math.prod(len(v) for v in lists)
    if count > MAX_CASES:
        sweep.fail(f"{count} cases; at most {MAX_CASES} are allowed")
    base = {k: v for k, v in data.items() if k != "sweep"}
    name = base.get("name", path.stem)
    combinations = list(itertools.product(*lists))
    labels = [",".join(f"{k}={_label(v)}" for k, v in zip(keys, combination)) for combination in combinations]
    if len(set(labels)) < len(labels):                  # values that print alike: number the cases
        labels = [f"{label},#{i + 1}" for i, label in enumerate(labels)]
    cases = []
    for combination, label in zip(combinations, labels):
        document = copy.deepcopy(base)
        for key, value in zip(keys, combination):
            _put(document, key, value, str(path))
        document["name"] = f"{name}[{label}]"
        case = _scenario(document, path, label)
        cases.append(dataclasses.replace(case, case_values={k: _label(v) if isinstance(v, dict) else v
                                                            for k, v in zip(keys, combination)}))
    return cases


def _label(value: Any) -> str:
    if isinstance(value, dict):            # a whole section swept: name it by its kind
        return str(value.get("kind", "mapping"))
    return format(value, "g") if isinstance(value, float) else str(value)


def _put(document: dict, key: str, value: Any, file: str) -> None:
    parts = key.split(".")
    node = document
    for i, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ScenarioError(file, f"sweep.{key}", f"{'.'.join(parts[:i + 1])} is not a mapping in the file")
        node = child
    node[parts[-1]] = value


def _scenario(data: Any, path: Path, case: str | None = None) -> Scenario:
    """The scenario in ``data`` (read from ``path``); ``case`` labels a sweep case in every error."""
    file = case_file(path, case)
    r = _Reader(file, data, "")
    r.check_keys(list(TOP_KEYS))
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
    metrics.check_keys(METRICS_KEYS)
    record = r.data.get("record", [])
    if not isinstance(record, list) or not all(isinstance(v, str) and "." in v for v in record):
        r.fail(f"expected a list of 'instance.variable' names, found {_describe(record)}", "record")
    fmu_dir = r.data.get("fmu_dir")
    if fmu_dir is not None and not isinstance(fmu_dir, str):
        r.fail(f"expected a path (string), found {_describe(fmu_dir)}", "fmu_dir")
    if r.has("system"):
        return _custom_scenario(r, path, duration, step, order, metrics, record)
    stage_signals: dict[str, Signal] = {}
    return Scenario(
        path=path,
        name=r.text("name", path.stem),
        description=r.text("description"),
        duration=duration,
        step=step,
        coupling=r.string("coupling", COUPLINGS, "gauss-seidel"),
        order=tuple(order) if order else None,
        stage_parameters=_stage_parameters(r.child("stage"), stage_signals),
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
        step_control=_step_control(r.child("step_control"), step, duration, r.data.get("instance_steps") or {})
        if r.has("step_control") else None,
        parameters=_parameters(r.child("parameters")),
        stage_signals=stage_signals,
        controller_kind=controller_kind(r.child("controller")),
        measurement_noise=_axis_signals(r.child("measurement_noise")),
    )
