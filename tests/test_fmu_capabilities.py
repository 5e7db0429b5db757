"""FMUs that end their own run or declare what the master may not do, built in C for the test.

``tests/c_fmus/stair.c``: ``x`` = the time, ``integral`` = the integral of the input ``u``; from
``end_time`` on it refuses steps (fmi2Discard), saying fmi2Terminated = true unless ``terminate`` is false.
"""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import warm_command
from c_fmus.build import build_stair, compiler

pytestmark = [pytest.mark.skipif(compiler() is None, reason="no C compiler (cc or gcc) on this machine"),
              pytest.mark.slow]          # a command-line run each, about 2 s


@pytest.fixture(scope="module")
def stairs(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("stairs")
    return {"variable": build_stair(out), "fixed": build_stair(out, variable_step=False),
            "once": build_stair(out, once_per_process=True)}


def scenario(tmp_path: Path, fmu: Path, parameters: str, source: str, instances: int = 1) -> Path:
    path = tmp_path / "stair.yaml"
    listed = "".join(f"    - {{name: stair{k or ''}, fmu: {fmu}, parameters: {{{parameters}}}}}\n" for k in range(instances))
    path.write_text(f"name: stair\nduration: 10\nstep: 0.5\nsystem:\n  instances:\n{listed}"
                    f"  sources:\n    - {{name: load, target: stair.u, signal: {source}}}\n"
                    f"record: [stair.x, stair.integral]\n")
    return path


def cosim(*args: str) -> subprocess.CompletedProcess:
    return warm_command.run(list(args), timeout=120)


def test_an_fmu_that_ends_its_run_ends_it_normally_as_fmpy_does(stairs, tmp_path):
    import fmpy

    path = scenario(tmp_path, stairs["variable"], "end_time: 3.0", "{kind: constant, value: 2}")
    done = cosim("run", str(path), "--out", str(tmp_path / "out"))
    assert done.returncode == 0, done.stderr
    assert "note: instance stair ended the run at t = 3 s (fmi2Terminated)" in done.stdout
    record = json.loads((tmp_path / "out" / "run.json").read_text())
    assert record["status"] == "complete" and record["ended_by"] == {"instance": "stair", "time": 3.0}
    ours = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    assert np.allclose(ours["time"], np.arange(7) * 0.5) and np.allclose(ours["stair.integral"], 2 * ours["time"])
    inputs = np.array([(0.0, 2.0), (10.0, 2.0)], dtype=[("time", float), ("u", float)])
    theirs = fmpy.simulate_fmu(str(stairs["variable"]), stop_time=10, output_interval=0.5, input=inputs,
                               start_values={"end_time": 3.0}, output=["x", "integral"])
    assert theirs["time"][-1] == 3.0 and theirs["time"][-2] == 3.0             # FMPy samples t = 3 s twice
    assert np.array_equal(ours["time"], theirs["time"][:-1])
    assert np.array_equal(ours["stair.x"], theirs["x"][:-1])
    assert np.array_equal(ours["stair.integral"], theirs["integral"][:-1])


def test_a_discard_with_an_error_and_without_fmi2terminated_stays_a_partial_run(stairs, tmp_path):
    path = scenario(tmp_path, stairs["variable"], "end_time: 3.0, terminate: false", "{kind: constant, value: 2}")
    done = cosim("run", str(path), "--out", str(tmp_path / "out"))
    assert done.returncode == 3
    assert ("error: run is PARTIAL: at t = 3 s (step 0.5 s): instance 'stair': fmi2DoStep failed with status 2 "
            "(discard).\n  [error] refusing the step at t = 3 s") in done.stderr
    assert json.loads((tmp_path / "out" / "run.json").read_text())["status"] == "partial"


@pytest.mark.parametrize("kind, times, final", [
    ("variable", [0, 0.5, 1, 1.25, 1.5], 2 * (10 - 1.25)),        # the step is split at the breakpoint
    ("fixed", [0, 0.5, 1, 1.5, 2], 2 * (10 - 1.5))])               # it acts at the next step instead
def test_a_breakpoint_off_the_grid_is_no_split_step_for_an_fmu_that_cannot_vary_its_step(stairs, tmp_path, kind,
                                                                                        times, final):
    """The fixed-step stair logs an error and fails any step of another length: the run completes."""
    path = scenario(tmp_path, stairs[kind], "", "{kind: step, time: 1.25, before: 0, after: 2}")
    done = cosim("run", str(path), "--out", str(tmp_path / "out"))
    assert done.returncode == 0, done.stderr
    frame = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    assert np.allclose(frame["time"].iloc[:5], times) and frame["stair.integral"].iloc[-1] == pytest.approx(final)
    record = json.loads((tmp_path / "out" / "run.json").read_text())
    assert record.get("breakpoints") == (None if kind == "variable" else
                                         "sources' breakpoints off the step grid act at the next communication "
                                         "point: stair cannot handle a variable communication step")
    check = cosim("check", str(path))
    assert check.returncode == 0, check.stderr
    assert ("  sources' breakpoints between communication points: " + (
        "split the step there (event-exact)" if kind == "variable" else
        "act at the next communication point (stair cannot handle a variable communication step)")) in check.stdout
    assert "canHandleVariableCommunicationStepSize " + ("True" if kind == "variable" else "False") in check.stdout
    assert "error-controlled steps: no: " in check.stdout and "needsExecutionTool False" in check.stdout


def test_two_instances_of_an_fmu_that_can_be_instantiated_once_per_process_are_refused(stairs, tmp_path):
    path = scenario(tmp_path, stairs["once"], "", "{kind: constant, value: 2}", instances=2)
    done = cosim("run", str(path), "--out", str(tmp_path / "out"))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert (f"{stairs['once']} declares canBeInstantiatedOnlyOncePerProcess, and the system has 2 instances of it "
            f"(stair, stair1): give each its own FMU file") in done.stderr
    one = scenario(tmp_path, stairs["once"], "", "{kind: constant, value: 2}")
    assert cosim("run", str(one), "--out", str(tmp_path / "one")).returncode == 0


def test_the_fixed_step_fmu_with_a_breakpoint_off_its_grid_gives_fmpys_results(stairs, tmp_path):
    """FMPy steps an FMU that cannot vary its step on its grid too: the input's jump at 1.25 s acts at 1.5 s."""
    import fmpy

    path = scenario(tmp_path, stairs["fixed"], "", "{kind: step, time: 1.25, before: 0, after: 2}")
    assert cosim("run", str(path), "--out", str(tmp_path / "out")).returncode == 0
    ours = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    inputs = np.array([(0.0, 0.0), (1.25, 0.0), (1.25, 2.0), (10.0, 2.0)], dtype=[("time", float), ("u", float)])
    theirs = fmpy.simulate_fmu(str(stairs["fixed"]), stop_time=10, output_interval=0.5, input=inputs,
                               output=["x", "integral"])
    assert np.array_equal(ours["time"], theirs["time"])
    assert np.array_equal(ours["stair.integral"], theirs["integral"]) and ours["stair.integral"].iloc[-1] == 17.0

