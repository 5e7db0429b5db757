"""`cosim run` survives its FMUs: each fault of the faulty FMU, run under the supervised worker.

Each test runs the command line as a user does (forked warm: ``warm_command.py``) and checks the exit code, the
one-line message, the files and their status, and that no temporary folder
is left behind.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from warm_command import WarmCommand, cosim, start

from cosim.errors import CosimError
from cosim.master.block_recorder import BlockRecorder, RecordedBlock


def faulty_scenario(tmp_path: Path, fmu: Path, fault: str, fault_time: float = 0.05, seconds: float = 1.0,
                    duration: float = 0.2, extra: str = "") -> Path:
    path = tmp_path / f"faulty_{fault}.yaml"
    path.write_text(f"name: faulty\nduration: {duration}\nstep: 0.01\n{extra}system:\n  instances:\n"
                    f"    - {{name: faulty_x, fmu: {fmu}, parameters: {{fault: {fault}, fault_time: {fault_time}, "
                    f"fault_seconds: {seconds}}}}}\nrecord: [faulty_x.x]\n")
    return path


@pytest.fixture
def tmpdir_(tmp_path) -> Path:
    folder = tmp_path / "tmp"
    folder.mkdir()
    return folder


def run_json(out: Path) -> dict:
    return json.loads((out / "run.json").read_text())


# fault -> exit code, the reason in run.json, rows recorded (t = 0 .. 0.05 s: 6 rows; the NaN row is the 7th)
FAULTS = {
    "segfault": (3, "instance faulty_x crashed (SIGSEGV) in fmi2DoStep at t = 0.05 s", 6),
    "abort": (3, "instance faulty_x crashed (SIGABRT) in fmi2DoStep at t = 0.05 s", 6),
    "exit": (3, "instance faulty_x ended the worker process (exit code 7) in fmi2DoStep at t = 0.05 s", 6),
    "raise": (3, "at t = 0.05 s (step 0.01 s): instance 'faulty_x': fmi2DoStep failed with status 3 (error)", 6),
    "discard": (3, "at t = 0.05 s (step 0.01 s): instance 'faulty_x': fmi2DoStep failed with status 2 (discard)", 6),
    "nan": (3, "simulation diverged at t = 0.06 s: faulty_x.x = nan", 7),
}


@pytest.mark.parametrize("fault", FAULTS)
def test_a_failing_fmu_ends_the_run_partial_with_the_instance_call_and_time_named(faulty_fmu, tmp_path, tmpdir_,
                                                                                   fault):
    code, reason, rows = FAULTS[fault]
    out = tmp_path / "out"
    done = cosim("run", str(faulty_scenario(tmp_path, faulty_fmu, fault)), "--out", str(out), tmpdir=tmpdir_)
    assert done.returncode == code, done.stderr
    assert f"error: run is PARTIAL: {reason}" in done.stderr
    assert "Traceback" not in done.stderr
    record = run_json(out)
    assert record["status"] == "partial" and record["reason"].startswith(reason)
    frame = pd.read_csv(out / "timeseries.csv")
    assert len(frame) == rows == record["steps_recorded"]
    assert frame["time"].iloc[5] == pytest.approx(0.05) and frame["faulty_x.x"].iloc[5] == pytest.approx(0.05)
    logged = ["fmu.log"] if fault in ("raise", "discard") else []        # only an FMU that said something
    assert sorted(p.name for p in out.iterdir()) == [*logged, "run.json", "timeseries.csv", "timeseries.parquet"]
    assert list(tmpdir_.iterdir()) == []                      # the worker's FMU folders are gone


def test_fmu_log_keeps_the_fmus_own_words_and_with_fmi_log_every_call(faulty_fmu, tmp_path, tmpdir_):
    out = tmp_path / "out"
    done = cosim("run", str(faulty_scenario(tmp_path, faulty_fmu, "discard")), "--out", str(out), "--fmi-log",
                 tmpdir=tmpdir_)
    assert done.returncode == 3
    # the error message shows the FMU's traceback by its ends; fmu.log keeps all of it, at the step's time (the
    # step is t(6) - t(5) of the grid, 0.06 - 0.05, as FMPy gives it)
    assert ("[error] faulty_x: do_step(t=0.05, h=0.009999999999999995) failed: ... ValueError: the fault 'discard' "
            "at fault_time 0.05 s") in done.stderr
    log = (out / "fmu.log").read_text().splitlines()
    error = next(k for k, line in enumerate(log) if "[error]" in line)
    assert log[error].split()[:3] == ["0.05", "faulty_x", "[error]"]
    assert any("Traceback (most recent call last):" in line for line in log[error:])
    calls = [line for line in log if "[call]" in line]
    steps = [line for line in calls if "fmi2DoStep(" in line]
    assert len(steps) == 6 and all(line.endswith("-> OK") for line in steps[:5])    # 0 .. 0.04 s
    assert "currentCommunicationPoint=0.05," in steps[5] and steps[5].endswith("-> DISCARD")
    assert 'fmi2SetString(' in calls[1] and "value=[b'discard']" in calls[1]
    plain = tmp_path / "plain"
    cosim("run", str(faulty_scenario(tmp_path, faulty_fmu, "discard")), "--out", str(plain), tmpdir=tmpdir_)
    assert "[call]" not in (plain / "fmu.log").read_text() and "[error]" in (plain / "fmu.log").read_text()


def test_a_healthy_run_records_every_instances_fmi_calls(faulty_fmu, tmp_path, tmpdir_):
    out = tmp_path / "out"
    done = cosim("run", str(faulty_scenario(tmp_path, faulty_fmu, "sleep", seconds=0.5)), "--out", str(out),
                 tmpdir=tmpdir_)
    assert done.returncode == 0, done.stderr
    calls = run_json(out)["fmi_calls"]["faulty_x"]
    # the slow step is found: 0.5 s in fmi2DoStep at 0.05 s; per step one fmi2DoStep and one fmi2GetReal
    assert calls["slowest_call"] == "fmi2DoStep" and calls["slowest_at_s"] == 0.05
    assert 0.5 <= calls["slowest_s"] < 0.9 and calls["slowest_s"] <= calls["total_s"] < calls["slowest_s"] + 0.3
    assert 2 * 20 <= calls["calls"] <= 2 * 20 + 10
    assert pd.read_csv(out / "timeseries.csv")["faulty_x.x"].iloc[-1] == pytest.approx(0.2)


@pytest.mark.slow
@pytest.mark.parametrize("where", ["command line", "scenario"])
def test_a_hung_fmu_is_stopped_after_the_step_timeout(faulty_fmu, tmp_path, tmpdir_, where):
    extra = "step_timeout: 1\n" if where == "scenario" else ""
    options = ("--step-timeout", "1") if where == "command line" else ()
    out = tmp_path / "out"
    started = time.monotonic()
    done = cosim("run", str(faulty_scenario(tmp_path, faulty_fmu, "hang", extra=extra)), "--out", str(out),
                 *options, tmpdir=tmpdir_)
    assert time.monotonic() - started < 10
    assert done.returncode == 3, done.stderr
    reason = "instance faulty_x did not return within 1 s (step_timeout) in fmi2DoStep at t = 0.05 s"
    assert f"error: run is PARTIAL: {reason}" in done.stderr
    assert run_json(out)["reason"] == reason and len(pd.read_csv(out / "timeseries.csv")) == 6
    assert list(tmpdir_.iterdir()) == []


def wait_for_block(out: Path, process: subprocess.Popen | WarmCommand, rows: int = 0) -> None:
    """Until the run's worker records rows (it is past loading the FMUs), and at least ``rows`` of them."""
    deadline = time.monotonic() + 30
    while (recorded := _recorded_rows(out)) is None or recorded < rows:
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.02)


def _recorded_rows(out: Path) -> int | None:
    """The rows in the block of the run into ``out`` that is going on; None before its worker made the block."""
    for block in out.parent.glob(f".{out.name}.new-*/.timeseries.block"):
        try:
            return RecordedBlock(block).rows
        except CosimError:                  # made, its header not written yet
            return 0
        except FileNotFoundError:           # the run ended meanwhile (its folder renamed into ``out``)
            return None
    return None


#: the worker starts the step at 0.05 s right after it records the row at 0.05 s; a signal must come once it
#: is in that step, not between the two (the run would then stop at the boundary: another outcome)
INTO_THE_STEP = 0.2


def wait_for_hang(out: Path, process: subprocess.Popen | WarmCommand) -> None:
    """Until the worker is in the step that hangs (at ``fault_time`` 0.05 s): its 6 rows, t = 0 .. 0.05 s, are
    recorded (polled, rather than a fixed wait long enough for a loaded machine)."""
    wait_for_block(out, process, rows=6)
    time.sleep(INTO_THE_STEP)


@pytest.mark.slow
@pytest.mark.parametrize("signum, code, reason", [(signal.SIGINT, 130, "interrupted by the user (SIGINT)"),
                                                  (signal.SIGTERM, 143, "stopped by SIGTERM")])
def test_a_signal_stops_a_hung_run_within_five_seconds_keeping_its_rows(faulty_fmu, tmp_path, tmpdir_, signum,
                                                                        code, reason):
    out = tmp_path / "out"
    process = start(["run", str(faulty_scenario(tmp_path, faulty_fmu, "hang")), "--out", str(out)], tmpdir_)
    wait_for_hang(out, process)
    process.send_signal(signum)
    sent = time.monotonic()
    _, stderr = process.communicate(timeout=30)
    assert 4.5 < time.monotonic() - sent < 8         # asked to stop, killed after 5 s
    assert process.returncode == code, stderr
    expected = f"{reason}; instance faulty_x did not stop within 5 s and was killed in fmi2DoStep at t = 0.05 s"
    assert f"error: run is PARTIAL: {expected}" in stderr and "Traceback" not in stderr
    assert run_json(out)["reason"] == expected and len(pd.read_csv(out / "timeseries.csv")) == 6
    assert list(tmpdir_.iterdir()) == []


def test_a_signal_stops_a_running_co_simulation_at_a_step_boundary(faulty_fmu, tmp_path, tmpdir_):
    """A run of 100 s of 10 ms steps, each 10 ms of wall time (the fault 'sleep' once, then quick steps)."""
    out = tmp_path / "out"
    scenario = faulty_scenario(tmp_path, faulty_fmu, "sleep", fault_time=0.1, seconds=0.8, duration=1000)
    process = start(["run", str(scenario), "--out", str(out)], tmpdir_)
    wait_for_block(out, process)
    time.sleep(0.3)                                   # inside the slow step at 0.1 s
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 130, stderr
    record = run_json(out)
    assert record["status"] == "partial" and record["reason"].startswith("interrupted by the user (SIGINT) at t = ")
    frame = pd.read_csv(out / "timeseries.csv")
    assert len(frame) > 11 and frame["time"].iloc[-1] < 1000      # the slow step finished: stopped after it
    assert frame["faulty_x.x"].iloc[-1] == pytest.approx(frame["time"].iloc[-1])
    assert list(tmpdir_.iterdir()) == []


def test_a_block_keeps_every_row_written_before_its_writer_died(tmp_path):
    path = tmp_path / "rows.block"
    pid = os.fork()
    if pid == 0:                                      # a writer that dies without finishing
        recorder = BlockRecorder(path, expected_rows=10)
        recorder.start(["a", "b"])
        for k in range(10_000):                       # past the reserve and across windows
            recorder.observe(k * 0.5, [k, -k])
        os.kill(os.getpid(), signal.SIGKILL)
    os.waitpid(pid, 0)
    block = RecordedBlock(path)
    frame = block.to_dataframe()
    assert block.columns == ("time", "a", "b") and len(frame) == 10_000 == block.rows
    assert (frame["a"].to_numpy() == np.arange(10_000)).all() and (frame["time"] == frame["a"] * 0.5).all()
    assert (frame["b"] == -frame["a"]).all()


def test_the_scenarios_unpacked_size_limit_reaches_the_fmu_loader(faulty_fmu, tmp_path, tmpdir_):
    size = sum(i.file_size for i in __import__("zipfile").ZipFile(faulty_fmu).infolist())
    out = tmp_path / "out"
    small = faulty_scenario(tmp_path, faulty_fmu, "none", extra=f"limits: {{fmu_unpacked_bytes: {size - 1}}}\n")
    done = cosim("run", str(small), "--out", str(out), tmpdir=tmpdir_)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert f"{faulty_fmu}: refused: it unpacks to " in done.stderr and "limits.fmu_unpacked_bytes" in done.stderr
    assert not out.exists() and list(tmpdir_.iterdir()) == []
    enough = faulty_scenario(tmp_path, faulty_fmu, "none", extra=f"limits: {{fmu_unpacked_bytes: {size}}}\n")
    assert cosim("run", str(enough), "--out", str(out), tmpdir=tmpdir_).returncode == 0


def test_a_sweep_records_a_failing_or_crashing_case_and_runs_the_others(faulty_fmu, tmp_path, tmpdir_):
    instance = "{{instances: [{{name: faulty_x, fmu: {fmu}, parameters: {{{parameters}}}}}]}}"
    cases = [instance.format(fmu=faulty_fmu, parameters=p)
             for p in ("fault: none", "fault: segfault, fault_time: 0.05", "fault: bogus")]
    path = faulty_scenario(tmp_path, faulty_fmu, "none", extra="")
    path.write_text(path.read_text() + "sweep:\n  system:\n" + "".join(f"    - {c}\n" for c in cases))
    out = tmp_path / "out"
    done = cosim("run", str(path), "--out", str(out), tmpdir=tmpdir_)
    assert done.returncode == 3 and "Traceback" not in done.stderr
    table = pd.read_csv(out / "sweep.csv")
    assert list(table["status"]) == ["complete", "partial", "partial"]
    assert table["reason"][1] == "instance faulty_x crashed (SIGSEGV) in fmi2DoStep at t = 0.05 s"
    assert "reported errors during initialization" in table["reason"][2] and "got 'bogus'" in table["reason"][2]
    assert "faulty[system=mapping,#3]: run is PARTIAL: " in done.stderr
    assert [c["status"] for c in run_json(out)["cases"]] == ["complete", "partial", "partial"]
    assert run_json(out / "faulty[system=mapping,#3]")["status"] == "partial"
    assert list(tmpdir_.iterdir()) == []


@pytest.mark.slow
def test_a_run_stopped_after_steps_that_recorded_one_row_keeps_it(faulty_fmu, tmp_path, tmpdir_):
    """With output_interval the first steps record nothing: a stop then is after steps, not before them."""
    out = tmp_path / "out"
    scenario = faulty_scenario(tmp_path, faulty_fmu, "sleep", fault_time=0.1, seconds=0.8, duration=1000,
                               extra="output_interval: 500\n")
    process = start(["run", str(scenario), "--out", str(out)], tmpdir_)
    wait_for_block(out, process)
    time.sleep(0.3)                                   # inside the slow step at 0.1 s: one row (t = 0) recorded
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 130 and "nothing was written" not in stderr, stderr
    assert run_json(out)["status"] == "partial" and run_json(out)["steps_recorded"] == 1


@pytest.mark.slow
@pytest.mark.parametrize("how", ["SIGHUP", "SIGKILL"])
def test_a_supervisor_that_dies_takes_its_worker_along_and_frees_the_folder(faulty_fmu, tmp_path, tmpdir_, how):
    out = tmp_path / "out"
    hung = faulty_scenario(tmp_path, faulty_fmu, "hang")
    process = start(["run", str(hung), "--out", str(out)], tmpdir_)
    wait_for_hang(out, process)
    worker = [p for p in Path("/proc").iterdir() if p.name.isdigit() and _parent(p) == process.pid]
    assert len(worker) == 1
    process.send_signal(getattr(signal, how))
    _, stderr = process.communicate(timeout=30)
    if how == "SIGHUP":                       # as SIGTERM: the worker asked to stop, then killed; 129
        assert process.returncode == 129 and "stopped by SIGHUP (the terminal went away)" in stderr
        assert run_json(out)["status"] == "partial"
    deadline = time.monotonic() + 10
    while _running(worker[0]) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _running(worker[0])                                                     # no orphan goes on
    again = cosim("run", str(faulty_scenario(tmp_path, faulty_fmu, "none")), "--out", str(out), tmpdir=tmpdir_)
    assert again.returncode == 0, again.stderr              # the lock is free, the leftovers are removed
    assert not list(out.parent.glob(".out.new-*")) and not list(out.parent.glob(".out.old-*"))


def _running(proc: Path) -> bool:
    """Whether the process of ``/proc/PID`` still runs: neither gone nor a zombie (dead, not yet reaped: where
    nothing reaps orphans at once, waiting for it to be gone took the whole 10 s)."""
    try:
        return "zombie" not in (proc / "status").read_text()
    except OSError:
        return False


def _parent(proc: Path) -> int | None:
    try:
        return int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, ValueError, IndexError):
        return None


def test_the_current_folder_or_one_above_it_is_refused_as_out(faulty_fmu, tmp_path, tmpdir_):
    scenario = faulty_scenario(tmp_path, faulty_fmu, "none")
    for out in (".", str(tmp_path / "sub" / "..")):
        done = cosim("run", str(scenario), "--out", out, tmpdir=tmpdir_, cwd=tmp_path)
        assert done.returncode == 2 and "Traceback" not in done.stderr
        assert f"error: --out {out}: the current folder or a folder above it cannot hold a run" in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["faulty_none.yaml", "tmp"]


@pytest.mark.slow
def test_a_worker_killed_from_outside_is_named_as_such(faulty_fmu, tmp_path, tmpdir_):
    """As the kernel's out-of-memory killer does: SIGKILL to the worker, not sent by cosim."""
    out = tmp_path / "out"
    process = start(["run", str(faulty_scenario(tmp_path, faulty_fmu, "hang")), "--out", str(out)], tmpdir_)
    wait_for_hang(out, process)
    worker = next(p for p in Path("/proc").iterdir() if p.name.isdigit() and _parent(p) == process.pid)
    os.kill(int(worker.name), signal.SIGKILL)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 3
    reason = "instance faulty_x was killed (SIGKILL, not by cosim: out of memory?) in fmi2DoStep at t = 0.05 s"
    assert f"error: run is PARTIAL: {reason}" in stderr and run_json(out)["reason"] == reason


def test_a_study_case_is_supervised_too(faulty_fmu, tmp_path):
    """compare, report and the stable-step search run each case through simulate_or_stop: an FMU that
    segfaults makes the case partial, and this process (the study's) goes on."""
    from cosim.processes.supervisor import simulate_or_stop
    from cosim.scenario.scenario_loader import load_scenario

    result = simulate_or_stop(load_scenario(faulty_scenario(tmp_path, faulty_fmu, "segfault")), None)
    assert result.status == "partial" and result.reason == ("instance faulty_x crashed (SIGSEGV) in fmi2DoStep at "
                                                           "t = 0.05 s")
    assert len(result.results) == 6 and result.results["faulty_x.x"].iloc[-1] == pytest.approx(0.05)


def test_a_divergence_in_the_worker_is_still_a_divergence_with_its_facts():
    """Every error pickles as itself (a worker's result carries its error home): a divergence keeps its facts, an
    interruption its exit code, a scenario error its key."""
    import pickle

    from cosim.errors import RunInterrupted, ScenarioError, SimulationDiverged

    error = pickle.loads(pickle.dumps(SimulationDiverged(0.06, "faulty_x.x", float("nan"), 1e6)))
    interrupted = pickle.loads(pickle.dumps(RunInterrupted("stopped by SIGTERM", 143)))
    assert (type(interrupted), str(interrupted), interrupted.exit_code) == (RunInterrupted, "stopped by SIGTERM", 143)
    scenario = pickle.loads(pickle.dumps(ScenarioError("s.yaml", "stage.Kx", "unknown key", 7, 9)))
    assert (scenario.key, scenario.line, str(scenario)) == ("stage.Kx", 7, "s.yaml: line 7, column 9: stage.Kx: unknown key")
    assert isinstance(error, SimulationDiverged) and (error.time, error.signal, error.limit) == (0.06, "faulty_x.x",
                                                                                                 1e6)
    assert str(error) == "simulation diverged at t = 0.06 s: faulty_x.x = nan (|value| > 1e+06 or not finite)"
