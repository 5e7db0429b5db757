"""Scenario files (YAML): what to simulate, read into a validated ``Scenario``.

Every error names the file (and the sweep case), the key path with its line
and column, the value found and what was expected; unknown keys get the
closest valid key.  YAML is read with the safe loader (no Python objects)
and duplicate keys are refused.  The format is documented in the README
("Scenario files"); ``sweep.py`` expands a file with a ``sweep``.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from cosim.errors import ScenarioError
from cosim.models.ranges import NON_NEGATIVE, POSITIVE, Range
from cosim.scenario.limits import read_limits
from cosim.scenario.reader import Reader, describe
from cosim.scenario.run_names import name_problem
from cosim.scenario.settings import (
    COUPLINGS,
    DEFAULT_STEP_TIMEOUT,
    METRICS_KEYS,
    Scenario,
    output_interval_problem,
    read_step_control,
    timing_problem,
)
from cosim.scenario.system_section import read_system
from cosim.scenario.xy_setup import SECTIONS, read_xy_setup
from cosim.scenario.yaml_source import locate, parse_yaml, read_text

TOP_KEYS = ("name", "description", "duration", "step", "coupling", "order", "stage", "controller", "references",
            "contour", "disturbances", "metrics", "divergence_limit", "fmu_dir", "record", "instance_steps",
            "approximation", "step_control", "parameters", "measurement_noise", "system", "step_timeout",
            "limits", "output_interval", "strict_fmus", "start_time", "stop_time")
#: the valid values of the top-level numbers (each read with it)
NUMBER_RANGES: dict[str, Range] = {"duration": POSITIVE, "step": POSITIVE, "output_interval": POSITIVE,
                                   "divergence_limit": POSITIVE, "step_timeout": NON_NEGATIVE}


def load_scenario(path: str | Path) -> Scenario:
    """One scenario; a file with a ``sweep`` is refused here (``cosim.scenario.sweep_cases.load_cases`` expands it)."""
    path = Path(path)
    text = read_text(path)
    data, positions = parse_yaml(text, path)
    try:
        if isinstance(data, dict) and "sweep" in data:
            raise ScenarioError(str(path), "sweep", "this file is a sweep of several cases: `cosim run` runs them "
                                                    "all, `cosim check` checks each, `cosim export --case NAME` "
                                                    "exports one")
        return dataclasses.replace(read_scenario(data, path, source=text), locations=positions)
    except ScenarioError as exc:
        raise locate(exc, positions) from None


def read_scenario(data: Any, path: Path, case: str | None = None, source: str | None = None) -> Scenario:
    """The scenario in ``data`` (read from ``path``, whose text is ``source``); ``case`` labels a sweep case in
    every error."""
    r = Reader(path, data, "", case)
    r.check_keys(list(TOP_KEYS))
    start_time = r.number("start_time", 0.0)
    stop_time = None
    if r.has("stop_time"):                    # the stop itself: start + (stop - start) may miss it by a rounding unit
        if r.has("duration"):
            r.fail("give the duration or the stop time, not both", "stop_time")
        stop_time = r.number("stop_time")
        if not stop_time > start_time:
            r.fail(f"the stop time must come after the start time {start_time:g} s, found {stop_time:g}", "stop_time")
        duration = stop_time - start_time
    else:
        duration = r.number("duration", valid=NUMBER_RANGES["duration"])
    step = r.number("step", valid=NUMBER_RANGES["step"])
    problem = timing_problem(duration, step)
    if problem:
        r.fail(problem[1], problem[0])
    order = r.data.get("order")
    if order is not None and (not isinstance(order, list) or not all(isinstance(o, str) for o in order)):
        r.fail(f"expected a list of instance names, found {describe(order)}", "order")
    metrics = r.child("metrics")
    metrics.check_keys(METRICS_KEYS)
    record = r.data.get("record", [])
    if not isinstance(record, list) or not all(isinstance(v, str) and "." in v for v in record):
        r.fail(f"expected a list of 'instance.variable' names, found {describe(record)}", "record")
    fmu_dir = r.data.get("fmu_dir")
    if fmu_dir is not None and not isinstance(fmu_dir, str):
        r.fail(f"expected a path (string), found {describe(fmu_dir)}", "fmu_dir")
    output_interval = (r.number("output_interval", valid=NUMBER_RANGES["output_interval"])
                       if r.has("output_interval") else None)
    if output_interval is not None and output_interval_problem(output_interval, duration, step):
        r.fail(output_interval_problem(output_interval, duration, step), "output_interval")
    name, description = r.text("name", path.stem), r.text("description")
    if case is None:                               # a sweep case's name is checked as its folder's (sweep_cases)
        problem = name_problem(name)
        if problem:
            r.fail(problem if r.has("name") else f"the file's name gives the scenario the name {name!r}, which "
                                                 f"{problem.split(': ')[0]}; give it a name with name:", "name")
    coupling = r.string("coupling", COUPLINGS, "gauss-seidel")
    strict_fmus = r.data.get("strict_fmus", False)
    if not isinstance(strict_fmus, bool):
        r.fail(f"expected true or false, found {describe(strict_fmus)}", "strict_fmus")
    if r.has("system"):
        for key in SECTIONS:
            if r.has(key):
                r.fail("belongs to the built-in X-Y system; with 'system:' give instances, connections and sources "
                       "there", key)
        system = read_system(r.child("system"))
        setup, own_steps = system, {i.name: i.step for i in system.instances if i.step}
    else:
        if start_time != 0.0:
            r.fail("the built-in X-Y system starts at t = 0 (its references, metrics and monolithic model do); "
                   "start_time is for a system of your own", "start_time")
        setup = read_xy_setup(r, step, (path.parent / fmu_dir) if fmu_dir else None)
        own_steps = r.data.get("instance_steps") or {}
    scenario = Scenario(
        path=path, name=name, description=description, duration=duration, step=step, coupling=coupling,
        order=tuple(order) if order else None,
        metrics_start=metrics.number("start", 0.0, minimum=0.0),
        divergence_limit=r.number("divergence_limit", 1e6, valid=NUMBER_RANGES["divergence_limit"]), setup=setup,
        record=tuple(record),
        step_timeout=r.number("step_timeout", DEFAULT_STEP_TIMEOUT,
                              valid=NUMBER_RANGES["step_timeout"]), output_interval=output_interval,
        step_control=read_step_control(r.child("step_control"), step, duration, own_steps)
        if r.has("step_control") else None,
        source=source, limits=read_limits(r.child("limits")), strict_fmus=strict_fmus,
        start_time=start_time, given_stop_time=stop_time)
    problem = scenario.work_problem()
    if problem:
        r.fail(problem[1], problem[0])
    return scenario
