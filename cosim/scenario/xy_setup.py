"""The built-in X-Y system's sections of a scenario file: stage, controller, references, disturbances, ...

They make an ``XYSetup``: what the built-in system (``cosim.xy.xy_system``) is
built from.  A scenario with a ``system:`` section of its own has none of them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.master.history import APPROXIMATIONS
from cosim.master.timebase import whole_ratio
from cosim.models import adaptive_fuzzy, integrators, pid, stage
from cosim.models.ranges import POSITIVE
from cosim.models.signals import Constant, Signal, circle
from cosim.scenario.reader import Reader, describe
from cosim.scenario.signal_readers import read_signal

#: the stage's axes (the stage model's Table 1 columns)
AXES = tuple(stage.DEFAULTS)
INTEGRATORS = {"euler": integrators.EULER, "heun": integrators.HEUN, "rk4": integrators.RK4}
FUZZY_INPUTS = {name: code for code, name in adaptive_fuzzy.FUZZY_INPUT_NAMES.items()}
STAGE_AXIS_KEYS = stage.PARAMETER_NAMES + ("position_start", "velocity_start")
STAGE_KEYS = ("integrator", "max_internal_step", *STAGE_AXIS_KEYS)
CONTROLLER_KEYS = ("k1", "k2", "r", "q11", "q12", "q22", "fuzzy_inputs", "theta_start")
CONTOUR_KEYS = ("kind", "radius", "angular_speed", "angle_step", "sample_time", "phase", "centre")
#: the valid values of the stage integrator's largest internal step [s]
MAX_INTERNAL_STEP_RANGE = POSITIVE
#: the sections that belong to the built-in system (a scenario with ``system:`` has none of them)
SECTIONS = ("stage", "controller", "references", "contour", "disturbances", "instance_steps", "approximation",
            "parameters", "measurement_noise")


@dataclass(frozen=True)
class XYSetup:
    """The built-in system's settings: the stage, one controller per axis, and what feeds them."""

    stage_parameters: dict[str, float | int]
    controller_parameters: dict[str, dict[str, float | int]]
    references: dict[str, Signal]
    disturbances: dict[str, Signal]
    fmu_dir: Path | None = None
    #: instance name -> its own communication step [s] (multi-rate); absent: the base ``step``
    instance_steps: dict[str, float] = field(default_factory=dict)
    #: connection target ('instance.variable') or 'default' -> approximation kind (zoh, linear, quadratic)
    approximation: dict[str, str] = field(default_factory=lambda: {"default": "zoh"})
    #: instance name -> FMI variable name -> value, applied after the built-in settings
    parameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: stage parameter (FMI name, e.g. ``x.Fc``) -> the signal it follows during the run
    stage_signals: dict[str, Signal] = field(default_factory=dict)
    #: which controller FMU each axis gets: a key of CONTROLLER_KINDS
    controller_kind: str = "adaptive_fuzzy"
    #: axis -> a signal added to the position its controller measures
    measurement_noise: dict[str, Signal] = field(default_factory=dict)


def read_xy_setup(r: Reader, step: float, fmu_dir: Path | None) -> XYSetup:
    """The built-in sections of the file ``r`` reads (at its top level)."""
    disturbances = r.child("disturbances")
    disturbances.check_keys(list(AXES))
    stage_signals: dict[str, Signal] = {}
    stage_parameters = _stage_parameters(r.child("stage"), stage_signals)
    controller_parameters = _controller_parameters(r.child("controller"))
    references = _references(r)
    return XYSetup(
        stage_parameters=stage_parameters,
        controller_parameters=controller_parameters,
        references=references,
        disturbances={axis: read_signal(disturbances.child(axis)) if disturbances.has(axis) else Constant(0.0)
                      for axis in AXES},
        fmu_dir=fmu_dir,
        instance_steps=_instance_steps(r.child("instance_steps"), step),
        approximation=_approximation(r, r.data.get("approximation")),
        parameters=_parameters(r.child("parameters")),
        stage_signals=stage_signals,
        controller_kind=controller_kind(r.child("controller")),
        measurement_noise=_axis_signals(r.child("measurement_noise")),
    )


def _axis_blocks(r: Reader, keys: tuple[str, ...]) -> dict[str, dict[str, Any]]:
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


def _stage_parameters(r: Reader, signals: dict[str, Signal]) -> dict[str, float | int]:
    """The stage's parameter values; signals for time-varying ones go into ``signals``."""
    r.check_keys([*STAGE_KEYS, *AXES])
    params: dict[str, float | int] = {
        "integrator": INTEGRATORS[r.string("integrator", tuple(INTEGRATORS), "rk4")],
        "max_internal_step": r.number("max_internal_step", 1e-4, valid=MAX_INTERNAL_STEP_RANGE),
    }
    for axis, block in _axis_blocks(r, STAGE_AXIS_KEYS).items():
        sub = r.at(block, r.key(axis))
        for name in STAGE_AXIS_KEYS:
            if not sub.has(name):
                continue
            if isinstance(sub.data[name], dict) and name in TIME_VARYING:
                signal = read_signal(sub.child(name))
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


def controller_kind(r: Reader) -> str:
    return r.string("kind", tuple(CONTROLLER_KINDS), "adaptive_fuzzy")


def _controller_parameters(r: Reader) -> dict[str, dict[str, float | int]]:
    kind = controller_kind(r)
    keys = CONTROLLER_KINDS[kind][1]
    r.check_keys(["kind", *keys, *AXES])
    result = {}
    for axis, block in _axis_blocks(r, keys).items():
        sub = r.at(block, r.key(axis))
        result[axis] = (_adaptive_fuzzy_parameters if kind == "adaptive_fuzzy" else _pid_parameters)(sub)
    return result


def _adaptive_fuzzy_parameters(sub: Reader) -> dict[str, float | int]:
    params: dict[str, float | int] = {n: sub.number(n) for n in ("k1", "k2", "r", "q11", "q12", "q22") if sub.has(n)}
    params["fuzzy_inputs"] = FUZZY_INPUTS[sub.string("fuzzy_inputs", tuple(FUZZY_INPUTS), "state")]
    try:
        adaptive_fuzzy.AdaptiveFuzzyLaw(adaptive_fuzzy.AdaptiveFuzzyParameters(**params))
    except ValueError as exc:
        sub.fail(str(exc))
    theta = sub.number("theta_start", 0.0)
    params.update({name: theta for name in adaptive_fuzzy.THETA_START_NAMES})
    return params


def _pid_parameters(sub: Reader) -> dict[str, float | int]:
    params: dict[str, float | int] = {n: sub.number(n) for n in ("kp", "ki", "kd") if sub.has(n)}
    try:
        pid.PidParameters(**params)
    except ValueError as exc:
        sub.fail(str(exc))
    params["integral"] = sub.number("integral_start", 0.0)
    return params


def _references(r: Reader) -> dict[str, Signal]:
    contour = r.child("contour") if r.has("contour") else None
    refs = r.child("references") if r.has("references") else None
    if (contour is None) == (refs is None):
        r.fail("give either 'references' (one signal per axis) or 'contour', not both and not neither",
               "references")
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
            contour.fail(f"expected a list of two finite numbers [X, Y], found {describe(centre)}", "centre")
        x, y = circle(contour.number("radius", positive=True), omega, contour.number("phase", 0.0),
                      (float(centre[0]), float(centre[1])))
        return {"x": x, "y": y}
    refs.check_keys(list(AXES))
    for axis in AXES:
        if not refs.has(axis):
            refs.fail("required key is missing (expected a signal mapping with 'kind')", axis)
    return {axis: read_signal(refs.child(axis)) for axis in AXES}


def _instance_steps(r: Reader, step: float) -> dict[str, float]:
    result = {}
    for name in r.data:
        if not isinstance(name, str):
            r.fail(f"keys must be instance names, found {describe(name)}")
        value = r.number(name, positive=True)
        if whole_ratio(value, step) is None:
            r.fail(f"{value:g} s is not a whole multiple of the base step {step:g} s (ratio {value / step:.9g}); "
                   f"multi-rate steps must be integer multiples", name)
        result[name] = value
    return result


def _approximation(top: Reader, data: Any) -> dict[str, str]:
    kinds = tuple(APPROXIMATIONS)
    if isinstance(data, str) or data is None:
        r = top.at({"approximation": data if data is not None else "zoh"}, "")
        return {"default": r.string("approximation", kinds)}
    r = top.at(data, "approximation")
    result = {"default": "zoh"}
    for key in r.data:
        if not isinstance(key, str) or (key != "default" and "." not in key):
            r.fail(f"keys must be 'default' or a connection target 'instance.variable', found {describe(key)}")
        result[key] = r.string(key, kinds)
    return result


def _parameters(r: Reader) -> dict[str, dict[str, Any]]:
    result = {}
    for instance in r.data:
        if not isinstance(instance, str):
            r.fail(f"keys must be instance names, found {describe(instance)}")
        values = r.child(instance)
        for name, value in values.data.items():
            if not isinstance(name, str):
                values.fail(f"keys must be FMI variable names, found {describe(name)}")
            if not isinstance(value, (bool, int, float, str)):
                values.fail(f"expected a number, true/false or text, found {describe(value)}", name)
        result[instance] = dict(values.data)
    return result


def _axis_signals(r: Reader) -> dict[str, Signal]:
    r.check_keys(list(AXES))
    return {axis: read_signal(r.child(axis)) for axis in AXES if r.has(axis)}
