"""The executor: a study's cases on N local processes give the same table whatever N; an interrupted sweep
resumes where it stopped; a case process that dies is a partial case; jobs travel by value; progress bars."""
from __future__ import annotations

import io
import json
import os
import pickle
import signal
import subprocess
import time
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest
import warm_command
from conftest import SCENARIOS, load_bench

from cosim.processes.case_job import CaseJob, case_key
from cosim.processes.executor import CaseEvent, run_cases
from cosim.processes.local_pool import LocalPool
from cosim.processes.stop_signals import StopSignals
from cosim.runs.manifest import fmu_identity
from cosim.runs.run_options import RunOptions
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides, with_stage_parameters
from cosim.studies.progress_bars import StudyProgress, wanted
from cosim.xy.xy_system import build_system

SWEEP = "\nsweep:\n  controller.k1: [1, 10, 5]\n"


def _cosim(*args: str, cwd) -> subprocess.CompletedProcess:
    return warm_command.run(list(args), cwd=cwd, timeout=600)


def _sweep(tmp_path: Path, duration: float) -> Path:
    """paper_circle.yaml for ``duration`` s, named gains, with three values of k1."""
    text = (SCENARIOS / "paper_circle.yaml").read_text().replace("name: paper_circle\n", "name: gains\n")
    path = tmp_path / "gains.yaml"
    path.write_text(text.replace("duration: 10.0\n", f"duration: {duration}\n") + SWEEP)
    return path


def _table(folder: Path) -> pd.DataFrame:
    return pd.read_csv(folder / "sweep.csv").drop(columns="wall_time_s")


def _jobs(fmu_dir, count=2, duration=0.01):
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=duration)
    fmus = tuple(fmu_identity(i.name, i.fmu) for i in build_system(scenario, fmu_dir).instances)
    return [CaseJob(f"case {k}", scenario, RunOptions(fmu_dir=str(fmu_dir)), fmus) for k in range(count)]


@pytest.mark.slow
def test_a_sweep_on_one_and_on_two_workers_gives_the_same_table(fmu_dir, tmp_path):
    sweep = _sweep(tmp_path, 0.1)
    for n in ("1", "2"):
        done = _cosim("run", str(sweep), "--fmu-dir", str(fmu_dir), "--workers", n, "--out", f"w{n}", cwd=tmp_path)
        assert done.returncode == 0, done.stderr
    one, two = _table(tmp_path / "w1"), _table(tmp_path / "w2")
    assert list(one["case"]) == ["gains[controller.k1=1]", "gains[controller.k1=10]", "gains[controller.k1=5]"]
    assert (one["status"] == "complete").all()
    pd.testing.assert_frame_equal(one, two)
    for case in one["case"]:            # each case's files too: the same rows whatever N
        assert (tmp_path / "w1" / case / "timeseries.csv").read_bytes() == \
            (tmp_path / "w2" / case / "timeseries.csv").read_bytes()
    assert "the paper (reported)" in done.stdout and "gains[controller.k1=10]" in done.stdout


@pytest.mark.slow
def test_a_temp_dir_too_deep_for_a_unix_socket_still_runs_the_study_and_leaves_nothing(fmu_dir, tmp_path):
    """multiprocessing puts the forkserver's socket under TMPDIR; under a deep one Python 3.11 failed with
    a traceback ("AF_UNIX path too long"): the socket's folder goes under /tmp, and is removed at exit."""
    deep = tmp_path / ("d" * 60) / ("e" * 40)
    deep.mkdir(parents=True)
    before = set(Path("/tmp").glob("pymp-*"))
    done = warm_command.run(["run", str(_sweep(tmp_path, 0.01)), "--fmu-dir", str(fmu_dir), "--workers", "2",
                             "--out", "w", "--no-figures"], cwd=tmp_path, timeout=600,
                            env={**os.environ, "TMPDIR": str(deep)})
    assert done.returncode == 0, done.stderr
    assert (_table(tmp_path / "w")["status"] == "complete").all() and len(_table(tmp_path / "w")) == 3
    assert list(deep.iterdir()) == [] and not _left_socket_folders(before)


def _left_socket_folders(before: set[Path]) -> list[Path]:
    """multiprocessing's folders under /tmp made since ``before`` whose socket no live process has bound: another
    test's study running meanwhile (the other xdist worker's) has its own folder, live, or gone a moment later."""
    def dead() -> list[Path]:
        bound = {line.split()[-1] for line in Path("/proc/net/unix").read_text().splitlines()[1:]}
        found = []
        for folder in set(Path("/tmp").glob("pymp-*")) - before:
            try:
                if not any(str(entry) in bound for entry in folder.iterdir()):
                    found.append(folder)
            except FileNotFoundError:       # removed meanwhile by its process
                pass
        return found

    return dead() and (time.sleep(1.0) or dead())


@pytest.mark.slow
def test_an_interrupted_sweep_resumes_running_only_the_missing_cases(fmu_dir, tmp_path):
    """The resumed table equals an uninterrupted run's: the ``--no-resume`` run at the end, which runs every case
    again into the same folder, is that run (one command fewer than a separate reference run)."""
    sweep = _sweep(tmp_path, 0.4)
    process = warm_command.WarmCommand(["run", str(sweep), "--fmu-dir", str(fmu_dir), "--workers", "1", "--out",
                                        "study", "--no-figures"], cwd=tmp_path)     # keyed: all three
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob(".study.new-*/gains[[]controller.k1=1]/run.json")):   # the first case written
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(0.02)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    stopped = pd.read_csv(tmp_path / "study" / "sweep.csv", keep_default_na=False)
    # the case running then is partial; a fast machine may have finished the second before the signal came
    done = int((stopped["status"] == "complete").sum())
    assert stopped["status"].iloc[0] == "complete" and len(stopped) < 3 and done < 3
    assert list(stopped["status"]) == ["complete"] * done + ["partial"] * (len(stopped) - done)
    assert all("interrupted by the user (SIGINT)" in r for r in stopped["reason"].iloc[done:])
    # a folder for each case in the table, none for the cases that never started, which make the study partial
    assert sorted(p.name for p in (tmp_path / "study").iterdir() if p.is_dir()) == sorted(stopped["case"])
    not_run = [f"gains[controller.k1={k1}]" for k1 in (1, 10, 5)][len(stopped):]          # the order of SWEEP
    record = json.loads((tmp_path / "study" / "run.json").read_text())
    assert record["status"] == "partial" and record["not_run"] == not_run
    assert f"{len(not_run)} of 3 cases not run (interrupted by the user (SIGINT))" in record["reason"]
    assert f"error: study is PARTIAL: interrupted by the user (SIGINT): {len(not_run)} of 3 cases not run" in err
    first = (tmp_path / "study" / "gains[controller.k1=1]" / "timeseries.csv").stat().st_ino

    again = _cosim("run", str(sweep), "--fmu-dir", str(fmu_dir), "--workers", "2", "--out", "study", "--no-figures",
                   cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert (f"resumed: {done} of 3 cases taken from the earlier run in study; --no-resume runs every case again"
            in again.stderr)
    assert ("gains[controller.k1=1]: complete in the earlier run in study (same case_key): taken, not run"
            in again.stdout)
    assert (tmp_path / "study" / "gains[controller.k1=1]" / "timeseries.csv").stat().st_ino == first   # linked
    resumed = _table(tmp_path / "study")
    assert pd.read_csv(tmp_path / "study" / "sweep.csv")["wall_time_s"].iloc[0] == stopped["wall_time_s"].iloc[0]

    fresh = _cosim("run", str(sweep), "--fmu-dir", str(fmu_dir), "--no-resume", "--out", "study", "--no-figures",
                   cwd=tmp_path)
    assert fresh.returncode == 0 and "resumed" not in fresh.stderr and "taken, not run" not in fresh.stdout
    pd.testing.assert_frame_equal(resumed, _table(tmp_path / "study"))


def test_a_case_is_keyed_by_what_it_computes_not_by_where_its_fmus_lie(fmu_dir, tmp_path):
    job = _jobs(fmu_dir, 1)[0]
    assert pickle.loads(pickle.dumps(job)) == job                      # by value: no open handle
    copy = tmp_path / "copies"
    copy.mkdir()
    for path in {f["path"] for f in job.fmus}:           # the controller FMU serves two instances
        os.link(path, copy / Path(path).name)
    moved = job.relocated(copy)
    assert {i.fmu.parent for i in build_system(moved.scenario, moved.fmu_dir).instances} == {copy}
    assert case_key(moved) == case_key(job)
    changed = CaseJob(job.key, with_stage_parameters(job.scenario, {"x.Fc": 0.2}), job.options, job.fmus)
    assert case_key(changed) != case_key(job)
    logged = CaseJob(job.key, job.scenario, replace(job.options, fmi_log=True, step_timeout=5.0), job.fmus)
    assert case_key(logged) == case_key(job)
    # --no-figures is keyed when given (that case's folder has no figures), and an earlier run's key, made before
    # the option existed, is the same as a run's with its default
    assert "no_figures" not in job.options.keyed()
    drawn, numbers = (CaseJob(job.key, job.scenario, replace(job.options, no_figures=given), job.fmus)
                      for given in (False, True))
    assert case_key(drawn) == case_key(job) != case_key(numbers)


def test_the_forkserver_preloads_what_more_cases_need_than_there_are_workers(tmp_path, monkeypatch):
    """Drawing (pyplot) and solving (scipy) are imported first only where a worker runs two such cases or more."""
    import cosim.processes.local_pool as pool

    scenario = load_scenario(SCENARIOS / "paper_circle.yaml")

    def jobs(n: int, monolithic: bool = False, files: bool = True, figures: bool = True) -> list[CaseJob]:
        return [CaseJob(f"{'monolithic' if monolithic else 'cosim'} {k}", scenario,
                        RunOptions(monolithic=monolithic, no_figures=not figures), out_dir=tmp_path if files else None)
                for k in range(n)]

    base = ["cosim.processes.local_pool", "pandas", "pyarrow.parquet"]
    fmpy = ["fmpy", "fmpy.fmi2", "fmpy.fmi1", "fmpy.logging"]
    assert pool.forkserver_preload(jobs(2), 2) == base + fmpy
    assert pool.forkserver_preload(jobs(3), 2) == base + fmpy + ["matplotlib.pyplot"]
    assert pool.forkserver_preload(jobs(3, files=False), 2) == base + fmpy
    assert pool.forkserver_preload(jobs(3, figures=False), 2) == base + fmpy             # --no-figures
    assert pool.forkserver_preload(jobs(3, monolithic=True), 2) == base + ["matplotlib.pyplot", "scipy.integrate"]
    assert pool.forkserver_preload(jobs(2, monolithic=True) + jobs(1), 1) == base + fmpy + ["matplotlib.pyplot",
                                                                                             "scipy.integrate"]
    seen = []

    def context(preload):
        seen.append(preload)
        raise RuntimeError("stop here")

    monkeypatch.setattr(pool, "_context", context)
    with pytest.raises(RuntimeError, match="stop here"):
        list(LocalPool(2).run(jobs(5), StopSignals(), lambda event: None))
    assert seen == [base + fmpy + ["matplotlib.pyplot"]]


@pytest.mark.slow
def test_outcomes_come_in_the_jobs_order_and_a_killed_case_process_is_a_partial_case(fmu_dir):
    jobs = _jobs(fmu_dir, 3, duration=1.0)        # long enough to report progress (0.2 s runs in 0.08 s now)
    events: list[CaseEvent] = []

    def kill_case_1(event: CaseEvent) -> None:
        events.append(event)
        if event.kind == "progress" and event.key == "case 1" and not any(e.kind == "killed" for e in events):
            pid = next(c.process.pid for c in running_pool if c.job.key == "case 1")
            os.kill(pid, signal.SIGKILL)
            events.append(CaseEvent("killed", "case 1"))

    running_pool: list = []
    backend = LocalPool(2)
    real_start = backend._start

    def start(context, job):
        case = real_start(context, job)
        running_pool.append(case)
        return case

    backend._start = start
    with StopSignals() as stops:
        outcomes = run_cases(jobs, backend, stops, kill_case_1)
    assert [o.key for o in outcomes] == ["case 0", "case 1", "case 2"]
    assert [o.status for o in outcomes] == ["complete", "partial", "complete"]
    assert outcomes[1].reason == "the case's process was killed by SIGKILL before it reported an outcome"
    assert outcomes[0].rows == outcomes[2].rows == 5001 and outcomes[0].results["time"].iloc[-1] == pytest.approx(1.0)
    kinds = [e.kind for e in events if e.key == "case 0"]
    assert kinds[0] == "started" and kinds[-1] == "finished" and "progress" in kinds


@pytest.mark.slow
def test_two_scenario_files_are_one_study_that_needs_an_out_folder(tmp_path):
    done = _cosim("run", str(SCENARIOS / "paper_circle.yaml"), str(SCENARIOS / "paper_circle_gains_swapped.yaml"),
                  cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr == "error: 2 scenario files are one study: give --out FOLDER for it\n"
    bad = _cosim("run", str(SCENARIOS / "paper_circle.yaml"), "--workers", "0", cwd=tmp_path)
    assert bad.returncode == 2 and "--workers: expected a whole number >= 1, got '0'" in bad.stderr


def test_no_bar_without_a_terminal_or_with_quiet():
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    assert wanted(False, Terminal()) and not wanted(True, Terminal()) and not wanted(False, io.StringIO())
    with StudyProgress("study", 3, enabled=False) as bar:
        bar.report(CaseEvent("started", "a"))
        assert bar.running == {"a"}


@pytest.mark.slow
def test_the_studies_bench_measures_every_figure(fmu_dir):
    bench = load_bench("studies")
    # one case per study: every figure and every line of the script run as with 8 (a case costs about a second,
    # its files and figures written, on one and on two workers)
    figures = bench.measure(str(SCENARIOS / "paper_circle.yaml"), cases=1, duration=0.01, rounds=1, fmu_dir=fmu_dir)
    json.dumps(figures, allow_nan=False)
    assert len(figures["one_worker_s"]) == len(figures["two_workers_s"]) == 1
    assert figures["speedup_median"] == pytest.approx(figures["one_worker_s"][0] / figures["two_workers_s"][0])
    assert figures["met_on_noisy_machine"] == (figures["speedup_median"] >= 1.6) and figures["pinned"] is False
