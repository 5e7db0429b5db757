"""Any FMU in, run as FMPy runs it (issue 28): lenient loading, event rows, the last sample, the grid, texts and
booleans from tables, and ``cosim simulate`` for one FMU, each on an FMU built for it (``tests/c_fmus/stair.c``)
and on the Reference FMUs, against ``fmpy.simulate_fmu``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import warm_command
from c_fmus.build import build_stair, compiler
from conftest import REFERENCE_FMUS

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler (cc or gcc) on this machine")
needs_reference_fmus = pytest.mark.skipif(not REFERENCE_FMUS.is_dir(), reason=f"needs the Reference FMUs ({REFERENCE_FMUS})")

#: the schema breach of Test-FMUs' Stair: an Integer declared continuous
CONTINUOUS_INTEGER = ('<ScalarVariable name="counter" valueReference="1" causality="output" variability="discrete">',
                      '<ScalarVariable name="counter" valueReference="1" causality="output" variability="continuous">')
BREACH = 'The variable "counter" (line 9) is of type Integer and must have variability != "continuous".'


@pytest.fixture(scope="module")
def stairs(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("stairs")
    return {"variable": build_stair(out), "fixed": build_stair(out, variable_step=False),
            "loose": build_stair(out, name="StairLoose", edit=CONTINUOUS_INTEGER),
            # enable (Boolean input, start false) on terminate's value reference (a Boolean parameter, start true)
            "clash": build_stair(out, name="StairClash", edit=('name="enable" valueReference="8"',
                                                               'name="enable" valueReference="4"')),
            # enable (Boolean) on level's value reference (Integer): another base type, allowed
            "across": build_stair(out, name="StairAcross", edit=('name="enable" valueReference="8"',
                                                                 'name="enable" valueReference="7"'))}


def cosim(*args: str, cwd: Path | None = None, env: dict | None = None):
    return warm_command.run(list(args), cwd=cwd, env=env, timeout=120)


def scenario(tmp_path: Path, fmu: Path, *, duration: float = 10, step: float = 0.5, parameters: str = "",
             sources: str = "", record: str = "stair.x, stair.integral", extra: str = "", system: str = "") -> Path:
    """A scenario of one stair (or of ``system``'s instances and connections instead)."""
    path = tmp_path / "stair.yaml"
    instances = system or f"  instances:\n    - {{name: stair, fmu: {fmu}, parameters: {{{parameters}}}}}\n"
    path.write_text(f"name: stair\nduration: {duration}\nstep: {step}\n{extra}system:\n{instances}"
                    + (f"  sources:\n{sources}" if sources else "") + f"record: [{record}]\n")
    return path


def run(tmp_path: Path, path: Path, *args: str, env: dict | None = None) -> tuple:
    done = cosim("run", str(path), "--out", str(tmp_path / "out"), *args, env=env)
    csv = tmp_path / "out" / "timeseries.csv"                 # "NA" is a text there, not a missing value
    frame = pd.read_csv(csv, keep_default_na=False, na_values=[""]) if (tmp_path / "out" / "run.json").is_file() \
        else None
    record = json.loads((tmp_path / "out" / "run.json").read_text()) if frame is not None else None
    return done, frame, record


# -- lenient loading, strict on request ----------------------------------------------------------------
def test_a_schema_breach_that_leaves_the_fmu_usable_is_a_warning_on_screen_in_run_json_and_in_check(stairs,
                                                                                                    tmp_path):
    path = scenario(tmp_path, stairs["loose"], sources="    - {name: u, target: stair.u, signal: {kind: constant, "
                                                        "value: 2}}\n")
    done, frame, record = run(tmp_path, path)
    assert done.returncode == 0, done.stderr
    assert (f"warning: {stairs['loose']}: modelDescription.xml breaks the FMI 2.0 schema; run as FMPy runs it "
            f"(strict_fmus: true, or --strict-fmus, refuses it):\n  - {BREACH}\n") in done.stderr
    assert record["fmu_warnings"] == {str(stairs["loose"]): [BREACH]} and record["status"] == "complete"
    assert frame["stair.integral"].iloc[-1] == 20.0
    check = cosim("check", str(path))
    assert check.returncode == 0 and f"  - {BREACH}" in check.stdout


@pytest.mark.parametrize("how", ["key", "flag"])
def test_strict_fmus_makes_every_breach_an_error(stairs, tmp_path, how):
    path = scenario(tmp_path, stairs["loose"], extra="strict_fmus: true\n" if how == "key" else "")
    flags = ("--strict-fmus",) if how == "flag" else ()
    for command in (("run", str(path), "--out", str(tmp_path / "out"), *flags), ("check", str(path), *flags)):
        done = cosim(*command)
        assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
        assert (f"error: {path}: {stairs['loose']}: modelDescription.xml breaks the FMI 2.0 schema, and strict_fmus "
                f"refuses it:\n  - {BREACH}\n") in done.stderr
    assert not (tmp_path / "out").exists()
    assert cosim("run", str(scenario(tmp_path, stairs["variable"], extra="strict_fmus: true\n")), "--out",
                 str(tmp_path / "valid")).returncode == 0                   # a valid FMU runs strict


def test_a_value_reference_twice_in_one_base_type_is_refused_and_across_base_types_allowed(stairs, tmp_path):
    from cosim.master.fmi.archive import read_description

    done = cosim("run", str(scenario(tmp_path, stairs["clash"])), "--out", str(tmp_path / "out"))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert (f"{stairs['clash']}: not a valid FMU: the Boolean variables 'terminate' (line 12) and 'enable' (line 16) "
            f"share value reference 4, and both have a start value") in done.stderr
    across = read_description(stairs["across"])
    assert {(v.type, v.valueReference) for v in across.modelVariables if v.name in ("level", "enable")} == {
        ("Integer", 7), ("Boolean", 7)}


# -- the last sample of an FMU-ended run -----------------------------------------------------------------
@pytest.mark.parametrize("compiled", ["1", "0"])
def test_an_fmu_that_ends_inside_a_step_has_its_last_sample_recorded_there_as_fmpy_records_it(stairs, tmp_path,
                                                                                               compiled):
    import fmpy

    path = scenario(tmp_path, stairs["variable"], parameters="end_time: 8.8, stop_inside: true",
                    sources="    - {name: u, target: stair.u, signal: {kind: constant, value: 2}}\n")
    done, ours, record = run(tmp_path, path, env={**os.environ, "COSIM_COMPILED_STEPS": compiled})
    assert done.returncode == 0, done.stderr
    assert ("note: instance stair ended the run at t = 8.8 s (fmi2Terminated), in the step from 8.5 s: its last "
            "sample is recorded there") in done.stdout
    assert record["status"] == "complete" and record["ended_by"] == {"instance": "stair", "time": 8.8}
    assert (record["stepping"] == "compiled") == (compiled == "1")
    assert list(ours["time"].iloc[-3:]) == [8.0, 8.5, 8.8]
    assert ours["stair.integral"].iloc[-1] == pytest.approx(17.6, abs=1e-12) and ours["stair.x"].iloc[-1] == 8.8
    inputs = np.array([(0.0, 2.0), (10.0, 2.0)], dtype=[("time", float), ("u", float)])
    theirs = fmpy.simulate_fmu(str(stairs["variable"]), stop_time=10, output_interval=0.5, input=inputs,
                               start_values={"end_time": 8.8, "stop_inside": True}, output=["x", "integral"])
    assert np.array_equal(ours["time"], theirs["time"]) and np.array_equal(ours["stair.x"], theirs["x"])
    assert np.array_equal(ours["stair.integral"], theirs["integral"])


def test_an_fmu_that_ends_its_run_on_reaching_the_stop_time_completed_it(stairs, tmp_path):
    """As an AMESim FMU that says fmi2Terminated in the step that reaches its stop time: not 'ended by'."""
    path = scenario(tmp_path, stairs["variable"], parameters="end_time: 9.999999995, stop_inside: true",
                    record="stair.x, stair.ended")
    done, ours, record = run(tmp_path, path)
    assert done.returncode == 0, done.stderr
    assert "ended the run" not in done.stdout and "ended_by" not in record and record["status"] == "complete"
    assert ours["time"].iloc[-1] == 10.0 and len(ours) == 21
    assert ours["stair.ended"].iloc[-1] == 1 and ours["stair.x"].iloc[-1] == 9.999999995     # it did terminate


def test_with_other_instances_an_fmu_that_ends_at_the_stop_time_ended_the_run_with_their_outputs_held(stairs,
                                                                                                    tmp_path):
    """The others' values at the stop time are not known when one ends the run: it is ended, not complete, and the
    message says their outputs are held."""
    system = (f"  instances:\n    - {{name: a, fmu: {stairs['variable']}, parameters: {{end_time: 9.999999995, "
              f"stop_inside: true}}}}\n    - {{name: b, fmu: {stairs['variable']}}}\n"
              f"  connections:\n    - a.x -> b.u\n    - b.integral -> a.u\n")
    done, ours, record = run(tmp_path, scenario(tmp_path, stairs["variable"], system=system, record="a.integral"))
    assert done.returncode == 0, done.stderr
    assert record["status"] == "complete" and record["ended_by"] == {"instance": "a", "time": 9.999999995}
    assert "(the other instances' outputs held from the step's start)" in done.stdout
    assert ours["time"].iloc[-1] == 9.999999995 and ours["a.x"].iloc[-1] == 9.999999995
    assert ours["b.integral"].iloc[-1] == ours["b.integral"].iloc[-2]            # b's held from 9.5 s


def test_a_recorded_variable_of_another_instance_ends_the_run_at_the_step_s_start(stairs, tmp_path):
    """Its value at the ended FMU's last time is unknown: no row is made up there."""
    system = (f"  instances:\n    - {{name: a, fmu: {stairs['variable']}, parameters: {{end_time: 8.8, "
              f"stop_inside: true}}}}\n    - {{name: b, fmu: {stairs['variable']}}}\n")
    done, ours, record = run(tmp_path, scenario(tmp_path, stairs["variable"], system=system, record="a.x, b.x"))
    assert done.returncode == 0 and record["ended_by"] == {"instance": "a", "time": 8.5}, done.stderr
    assert ours["time"].iloc[-1] == 8.5


def test_an_instance_on_a_step_of_its_own_ends_the_run_inside_its_step_not_the_base_step(stairs, tmp_path):
    system = (f"  instances:\n    - {{name: a, fmu: {stairs['variable']}, step: 1.0, parameters: {{end_time: 9.7, "
              f"stop_inside: true}}}}\n    - {{name: b, fmu: {stairs['variable']}}}\n"
              f"  connections:\n    - a.x -> b.u\n")
    done, ours, record = run(tmp_path, scenario(tmp_path, stairs["variable"], system=system, record="a.integral"))
    assert done.returncode == 0, done.stderr
    assert record["ended_by"] == {"instance": "a", "time": 9.7} and ours["time"].iloc[-1] == 9.7
    assert ours["a.x"].iloc[-1] == 9.7


def test_the_last_sample_is_recorded_behind_an_output_interval_too(stairs, tmp_path):
    path = scenario(tmp_path, stairs["variable"], parameters="end_time: 8.8, stop_inside: true",
                    extra="output_interval: 1.0\n")
    done, ours, record = run(tmp_path, path)
    assert done.returncode == 0, done.stderr
    assert list(ours["time"].iloc[-3:]) == [7.0, 8.0, 8.8] and ours["stair.x"].iloc[-1] == 8.8


# -- the grid -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("compiled", ["1", "0"])
def test_an_fmu_that_adds_up_its_steps_lands_on_every_communication_point(stairs, tmp_path, compiled):
    """The 20-sim case: the FMU's own time is the sum of the steps it is given.  With the constant h it misses
    the communication point in about a quarter of the steps (counted here); with t(n+1) - t(n) in none."""
    h, steps = 0.1, 1000
    summed, missed = 0.0, 0
    for n in range(1, steps + 1):
        summed += h
        missed += summed != n * h
    assert missed > 200                                   # what the constant step does: the test can fail
    path = scenario(tmp_path, stairs["variable"], duration=steps * h, step=h, parameters="accumulate: true",
                    record="stair.x, stair.lag")
    done, ours, record = run(tmp_path, path, env={**os.environ, "COSIM_COMPILED_STEPS": compiled})
    assert done.returncode == 0, done.stderr
    assert (record["stepping"] == "compiled") == (compiled == "1")
    assert np.array_equal(ours["stair.x"], ours["time"]) and not ours["stair.lag"].any()
    assert np.array_equal(ours["time"], np.arange(steps + 1) * h)


def test_a_stop_time_off_the_grid_takes_a_shorter_last_step_as_fmpy_does(stairs, tmp_path):
    import fmpy

    path = scenario(tmp_path, stairs["variable"], duration=10.3, sources="    - {name: u, target: stair.u, signal: "
                                                                         "{kind: constant, value: 2}}\n")
    done, ours, record = run(tmp_path, path)
    assert done.returncode == 0, done.stderr
    inputs = np.array([(0.0, 2.0), (20.0, 2.0)], dtype=[("time", float), ("u", float)])
    theirs = fmpy.simulate_fmu(str(stairs["variable"]), stop_time=10.3, output_interval=0.5, input=inputs,
                               output=["x", "integral"])
    assert list(ours["time"].iloc[-2:]) == [10.0, 10.3] and np.array_equal(ours["time"], theirs["time"])
    assert np.array_equal(ours["stair.integral"], theirs["integral"]) and record["status"] == "complete"


def test_a_system_that_starts_later_lands_on_its_breakpoints_and_records_its_output_interval(stairs, tmp_path):
    """start_time 1.05: the grid is 1.05 + n 0.1, a jump at 1.27 lands, the interval counts from the start."""
    path = scenario(tmp_path, stairs["variable"], duration=2.0, step=0.1, extra="start_time: 1.05\n",
                    sources="    - {name: u, target: stair.u, signal: {kind: step, time: 1.27, before: 0, after: 1}}\n")
    done, ours, record = run(tmp_path, path)
    assert done.returncode == 0 and record["start_time"] == 1.05, done.stderr
    assert ours["time"].iloc[0] == 1.05 and ours["time"].iloc[-1] == 3.05 and 1.27 in set(ours["time"])
    assert ours["stair.x"].iloc[0] == 1.05 and ours["stair.x"].iloc[-1] == pytest.approx(3.05, abs=1e-12)
    assert ours["stair.integral"].to_numpy() == pytest.approx(np.maximum(0.0, ours["time"] - 1.27), abs=1e-12)
    again = scenario(tmp_path, stairs["variable"], duration=2.0, step=0.1,
                     extra="start_time: 1.05\noutput_interval: 0.5\n")
    done, thinned, _ = run(tmp_path, again)
    assert done.returncode == 0 and list(thinned["time"]) == pytest.approx([1.05, 1.55, 2.05, 2.55, 3.05], abs=1e-12)


def test_a_jump_in_a_shorter_last_step_and_one_off_the_grid_both_land_as_fmpy_lands_them(stairs, tmp_path):
    import fmpy
    from fmpy.util import read_csv

    (tmp_path / "in.csv").write_text("time,u\n0,0\n0.52,0\n0.52,1\n2.025,1\n2.025,3\n3,3\n")
    done = cosim("simulate", str(stairs["variable"]), "--input", "in.csv", "--output", "x,integral", "--stop-time",
                 "2.05", "--step", "0.1", "--out", "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    ours = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    theirs = fmpy.simulate_fmu(str(stairs["variable"]), input=read_csv(str(tmp_path / "in.csv")), stop_time=2.05,
                               output_interval=0.1, output=["x", "integral"])
    assert {0.52, 2.025, 2.05} <= set(ours["time"]) and np.array_equal(ours["time"], theirs["time"])
    assert np.allclose(ours["Stair.integral"], theirs["integral"], rtol=1e-12, atol=1e-12)


def test_a_stop_time_off_the_grid_is_refused_for_an_fmu_that_cannot_vary_its_step(stairs, tmp_path):
    done = cosim("run", str(scenario(tmp_path, stairs["fixed"], duration=10.3)), "--out", str(tmp_path / "out"))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert ("the duration 10.3 s is not a whole number of steps of 0.5 s, and stair cannot take the shorter last "
            "step that would end the run (canHandleVariableCommunicationStepSize=\"false\"): give a duration of "
            "whole steps") in done.stderr


# -- event rows, texts and booleans from tables ---------------------------------------------------------------
def test_event_rows_texts_and_booleans_come_from_one_table(stairs, tmp_path):
    """u: the value before 2 s, then from it (an event row); note: texts, held; enable: true/false, held."""
    (tmp_path / "in.csv").write_text("time,u,note,enable\n0,1,hello,false\n2,1,hello,FALSE\n2,3,NA,true\n"
                                     "10,3,bye,true\n")
    sources = "".join(f"    - {{name: {c}, target: stair.{c}, signal: {{kind: table, file: in.csv, column: {c}}}}}\n"
                      for c in ("u", "note", "enable"))
    sources += "    - {name: level, target: stair.level, signal: {kind: points, points: [[0, 1], [2.25, 4]], " \
               "interpolation: previous}}\n"
    path = scenario(tmp_path, stairs["variable"], duration=5, sources=sources,
                    record="stair.integral, stair.heard, stair.enabled, stair.twice_level")
    done, ours, _ = run(tmp_path, path)
    assert done.returncode == 0, done.stderr
    ours = ours.set_index("time")
    assert ours.loc[2.0, "stair.integral"] == 2.0 and ours.loc[2.5, "stair.integral"] == 3.5      # 1 then 3
    assert ours.loc[2.0, "note"] == "NA" and ours.loc[2.0, "stair.heard"] == "hello"     # applied at the step
    assert ours.loc[2.5, "stair.heard"] == "NA" and ours.loc[5.0, "stair.heard"] == "NA"  # "NA" is a text
    assert list(ours["stair.enabled"].loc[[2.0, 2.5]]) == [0, 1]
    assert ours.loc[2.25, "stair.twice_level"] == 2 and ours.loc[2.5, "stair.twice_level"] == 8   # landed at 2.25


@pytest.mark.parametrize("table, key, message", [
    ("time,u\n0,0\n0.5,1\n0.5,2\n0.5,3\n", "file", "rows 3, 4 and 5 share t = 0.5: at most two rows may share a "
                                                   "time (the value before it, then the value from it)"),
    ("time,u\n0,0\n0.5,1\n0.4,2\n", "file", "times must not go back: row 4 (t = 0.4) comes after row 3 (t = 0.5)"),
    ("time,u\n0,a\n1,b\n", "", "source 'u' to stair.u: variable is Real, and the source gives texts; a text feeds "
                               "a String variable only"),
])
def test_a_table_s_bad_rows_are_named_by_their_row_numbers(stairs, tmp_path, table, key, message):
    (tmp_path / "in.csv").write_text(table)
    path = scenario(tmp_path, stairs["variable"], sources="    - {name: u, target: stair.u, signal: {kind: table, "
                                                          "file: in.csv, column: u}}\n")
    done = cosim("check", str(path))
    assert done.returncode == 2 and "Traceback" not in done.stderr and message in done.stderr, done.stderr
    assert not key or f"system.sources[0].signal.{key}: " in done.stderr


# -- cosim simulate ----------------------------------------------------------------------------------------
def _fmpy_columns(frame: pd.DataFrame, instance: str) -> dict[str, np.ndarray]:
    return {c.split(".", 1)[1]: frame[c].to_numpy() for c in frame.columns if c.startswith(instance + ".")}


def _assert_as_fmpy(ours: pd.DataFrame, theirs: np.ndarray, instance: str) -> None:
    """The same communication points, values within rounding (the tables interpolate with another formula), and
    the cross-check's criterion passed."""
    from fmpy.util import validate_result

    assert np.array_equal(ours["time"].to_numpy(), theirs["time"])
    columns = _fmpy_columns(ours, instance)
    assert set(columns) == set(theirs.dtype.names[1:])
    for name, values in columns.items():
        expected = theirs[name].astype(float)
        assert np.allclose(values.astype(float), expected, rtol=1e-12, atol=1e-12), name
    result = np.zeros(len(ours), dtype=[("time", float), *((n, float) for n in columns)])
    result["time"] = ours["time"]
    for name, values in columns.items():
        result[name] = values
    assert validate_result(result, theirs) == 0.0


@needs_reference_fmus
@pytest.mark.parametrize("model, options, fmpy_options", [
    ("BouncingBall", [], {}),
    ("Dahlquist", [], {}),
    ("VanDerPol", ["--set", "mu=2.5"], {"start_values": {"mu": 2.5}}),
    ("VanDerPol", ["--stop-time", "3.005", "--step", "0.01"], {"stop_time": 3.005, "output_interval": 0.01}),
    ("Dahlquist", ["--start-time", "6.28", "--stop-time", "14.65"], {"start_time": 6.28, "stop_time": 14.65}),
    ("Dahlquist", ["--stop-time", "0.05", "--step", "1"], {"stop_time": 0.05, "output_interval": 1}),
])
def test_cosim_simulate_runs_a_reference_fmu_as_fmpy_does(tmp_path, model, options, fmpy_options):
    import fmpy

    fmu = REFERENCE_FMUS / f"{model}.fmu"
    done = cosim("simulate", str(fmu), *options, "--out", str(tmp_path / "out"))
    assert done.returncode == 0, done.stderr
    theirs = fmpy.simulate_fmu(str(fmu), **fmpy_options)
    _assert_as_fmpy(pd.read_csv(tmp_path / "out" / "timeseries.csv"), theirs, model)


FEEDTHROUGH_INPUT = ("time,Float64_continuous_input,Float64_discrete_input,Int32_input,Boolean_input\n"
                     "0,0,0,0,0\n0.5,1,1,1,0\n0.5,2,3,5,1\n0.555,2.5,3,5,1\n0.555,7.5,3,5,1\n1.2345,2.5,4,6,0\n"
                     "2,0,4,6,0\n")


@needs_reference_fmus
@pytest.mark.parametrize("options", [[], ["--stop-time", "2.05", "--step", "0.1"]])
def test_cosim_simulate_takes_an_input_table_with_events_as_fmpy_does(tmp_path, options):
    """Event rows on and off the grid, a held discrete input that changes off it, a non-multiple stop time."""
    import fmpy
    from fmpy.util import read_csv

    (tmp_path / "in.csv").write_text(FEEDTHROUGH_INPUT)
    fmu = REFERENCE_FMUS / "Feedthrough.fmu"
    outputs = "Float64_continuous_output,Float64_discrete_output,Int32_output,Boolean_output"
    done = cosim("simulate", str(fmu), "--input", "in.csv", "--output", outputs, *options, "--out", "out",
                 cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    stop = {"stop_time": 2.05, "output_interval": 0.1} if options else {}
    theirs = fmpy.simulate_fmu(str(fmu), input=read_csv(str(tmp_path / "in.csv")), output=outputs.split(","), **stop)
    ours = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    assert {0.555, 1.2345} <= set(ours["time"])                   # landed on the events off the grid
    _assert_as_fmpy(ours, theirs, "Feedthrough")


@needs_reference_fmus
def test_a_simulate_run_keeps_its_scenario_which_reruns_and_runs_again(tmp_path):
    fmu = REFERENCE_FMUS / "Dahlquist.fmu"
    done = cosim("simulate", str(fmu), "--stop-time", "2", "--set", "k=2", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    folder = tmp_path / "results" / "Dahlquist"
    assert {p.name for p in folder.iterdir()} >= {"run.json", "scenario.yaml", "timeseries.csv"}
    text = (folder / "scenario.yaml").read_text()
    assert "parameters:\n      k: 2.0\n" in text and f"fmu: {fmu.resolve()}\n" in text
    printed = cosim("simulate", str(fmu), "--stop-time", "2", "--set", "k=2", "--print-scenario", cwd=tmp_path)
    assert printed.stdout == text and printed.returncode == 0
    frame = pd.read_csv(folder / "timeseries.csv")
    assert frame["Dahlquist.x"].iloc[-1] == pytest.approx(0.8 ** 20, rel=1e-12)   # x' = -k x: 20 Euler steps of 0.1 s
    rerun = cosim("rerun", str(folder), cwd=tmp_path)
    assert rerun.returncode == 0 and "byte-identical" in rerun.stdout, rerun.stdout + rerun.stderr
    again = cosim("run", str(folder / "scenario.yaml"), "--out", "again", cwd=tmp_path)
    assert again.returncode == 0 and (tmp_path / "again" / "timeseries.csv").read_bytes() == (
        folder / "timeseries.csv").read_bytes()


@needs_reference_fmus
@pytest.mark.parametrize("options, message", [
    (["--step", "nan"], "--step: expected a finite number > 0, got 'nan'"),
    (["--stop-time", "inf"], "--stop-time: expected a finite time, found inf"),
    (["--input", "bad_rows.csv"], "--input bad_rows.csv: rows 3, 4 and 5 share t = 0.5"),
    (["--input", "texts.csv"], "column 'Float64_continuous_input' holds texts, and Float64_continuous_input is Real"),
    (["--set", "kk=2"], "--set kk=2: Dahlquist.fmu has no variable 'kk'; did you mean k?"),
    (["--set", "k=two"], "--set k=two: k is Real; expected a number, found 'two'"),
    (["--set", "k"], "expected NAME=VALUE (such as k1=2.5), got 'k'"),
    (["--output", "y"], "--output y: Dahlquist.fmu has no variable 'y'"),
    (["--start-time", "3", "--stop-time", "2"], "--stop-time 2 s must come after --start-time 3 s"),
    (["--input", "in.csv"], "column 'u': Dahlquist.fmu has no variable 'u'"),
    (["--input", "missing.csv"], "--input"),
    ([], "nowhere.fmu: no such FMU file"),
])
def test_cosim_simulate_names_the_option_that_is_wrong(tmp_path, options, message):
    (tmp_path / "in.csv").write_text("time,u\n0,1\n")
    (tmp_path / "bad_rows.csv").write_text("time,k\n0,1\n0.5,1\n0.5,2\n0.5,3\n")
    (tmp_path / "texts.csv").write_text("time,Float64_continuous_input\n0,one\n")
    model = "Feedthrough" if "texts.csv" in options else "Dahlquist"
    if not options:
        done = cosim("simulate", "nowhere.fmu", cwd=tmp_path)
        assert done.returncode == 2 and message in done.stderr and "build-fmus" not in done.stderr, done.stderr
        return
    done = cosim("simulate", str(REFERENCE_FMUS / f"{model}.fmu"), *options, cwd=tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr and message in done.stderr, done.stderr
    assert not (tmp_path / "results").exists()
