"""The Dask backend against the local pool: a LocalCluster of two worker processes gives the same table.

The workers get everything by value: the test deletes the folder that holds
the scenario and the FMUs as soon as the first case has started, and the
later cases still run (from the FMUs cached on the workers).
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import warm_command
from conftest import SCENARIOS, load_bench

from cosim.errors import CosimError
from cosim.master.block_recorder import RecordedBlock
from cosim.processes import dask_backend as backend_module
from cosim.processes.case_job import CaseJob, case_key
from cosim.processes.dask_backend import DaskBackend
from cosim.processes.dask_task import cached, start_case_server
from cosim.processes.executor import run_cases
from cosim.processes.local_pool import LocalPool
from cosim.processes.stop_signals import REASONS, StopSignals
from cosim.runs.manifest import fmu_identity
from cosim.runs.run_options import RunOptions
from cosim.scenario.sweep_cases import cases_from_text
from cosim.studies.sweep_table import sweep_table
from cosim.xy.xy_system import build_system

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
CRASH = "instance faulty_x crashed (SIGSEGV) in fmi2DoStep at t = 0.05 s"


@pytest.fixture(scope="module")
def cluster():
    with DaskBackend("local") as backend:
        yield backend


#: a case that a test stops [s]: 2e6 steps, about 5 s through the compiled loop (1e5 steps took 0.23 s, and ended
#: before the first progress came, when the long cases lasted 1000 s)
LONG = 20000.0


def faulty_text(fmu: Path, fault: str, duration: float) -> str:
    return (f"name: faulty_{fault}\nduration: {duration}\nstep: 0.01\nsystem:\n  instances:\n"
            f"    - {{name: faulty_x, fmu: {fmu}, parameters: {{fault: {fault}, fault_time: 0.05}}}}\n"
            "record: [faulty_x.x]\n")


def jobs_in(folder: Path, fmu_dir: Path, faulty_fmu: Path, out: Path) -> list[CaseJob]:
    """Three cases of a short paper_circle sweep (writing their files into ``out``) and a segfaulting FMU, all
    read from copies in ``folder``."""
    folder.mkdir()
    fmus = folder / "fmus"
    shutil.copytree(fmu_dir, fmus)
    shutil.copy(faulty_fmu, folder / faulty_fmu.name)
    # 1 s: long enough that a case reports progress (0.3 s ran in 0.1 s once the master was twice as fast)
    text = ((SCENARIOS / "paper_circle.yaml").read_text().replace("duration: 10.0", "duration: 1.0")
            + "sweep: {controller.k1: [1, 5, 10]}\n")
    (folder / "sweep.yaml").write_text(text)
    cases = cases_from_text(text, folder / "sweep.yaml")
    (folder / "faulty.yaml").write_text(faulty_text(folder / faulty_fmu.name, "segfault", 0.2))
    crash = cases_from_text((folder / "faulty.yaml").read_text(), folder / "faulty.yaml")[0]
    jobs = []
    for case in [*cases[:2], crash, cases[2]]:
        options = RunOptions(fmu_dir=str(fmus))
        identities = tuple(fmu_identity(i.name, i.fmu) for i in build_system(case, fmus).instances)
        out_dir = None
        if case.case_values:
            out_dir = out / case.name
            out_dir.mkdir(parents=True)
        jobs.append(CaseJob(case.name, case, options, identities, out_dir))
    return jobs


@pytest.mark.slow
def test_a_local_cluster_gives_the_local_pools_table_with_nothing_read_from_the_submitting_side(
        cluster, fmu_dir, faulty_fmu, tmp_path):
    local_jobs = jobs_in(tmp_path / "local", fmu_dir, faulty_fmu, tmp_path / "local_out")
    dask_jobs = jobs_in(tmp_path / "dask", fmu_dir, faulty_fmu, tmp_path / "dask_out")
    events = []

    def report(event):
        events.append(event)
        if event.kind == "started" and (tmp_path / "dask").exists():
            shutil.rmtree(tmp_path / "dask")         # the scenario and every FMU: a worker must not need them

    with StopSignals() as stops:
        local = run_cases(local_jobs, LocalPool(2), stops)
        remote = run_cases(dask_jobs, cluster, stops, report)

    assert not (tmp_path / "dask").exists()
    assert [o.key for o in remote] == [j.key for j in dask_jobs]
    assert [o.status for o in remote] == ["complete", "complete", "partial", "complete"]
    assert remote[2].reason == local[2].reason == CRASH
    for ours, theirs in zip(remote, local):
        assert (ours.status, ours.reason, ours.metrics, ours.rows) == (theirs.status, theirs.reason, theirs.metrics,
                                                                       theirs.rows)
    tables = [sweep_table(results).drop(columns="wall_time_s") for results in (remote, local)]
    pd.testing.assert_frame_equal(*tables)
    assert tables[0]["contour.mean"].notna().sum() == 3

    for ours, theirs in zip(dask_jobs, local_jobs):
        if ours.out_dir is None:
            continue
        assert sorted(p.name for p in ours.out_dir.iterdir()) == sorted(p.name for p in theirs.out_dir.iterdir())
        assert (ours.out_dir / "timeseries.csv").read_bytes() == (theirs.out_dir / "timeseries.csv").read_bytes()
        manifest = json.loads((ours.out_dir / "run.json").read_text())["manifest"]
        assert manifest["options"]["fmu_dir"] == str(tmp_path / "dask" / "fmus")     # where a rerun finds them
        assert manifest["case_key"] == case_key(ours)               # as here, FMU paths aside: a resumed study finds it
    assert {e.key for e in events if e.kind == "started"} == {j.key for j in dask_jobs}
    assert cluster.describe() == "a Dask LocalCluster of 2 worker processes"
    assert re.fullmatch(r"http://127\.0\.0\.1:\d+/status", cluster.dashboard)
    assert any(e.kind == "progress" and e.time > 0 for e in events)


@pytest.mark.slow
def test_a_stop_reaches_the_running_cases_and_starts_no_other(cluster, faulty_fmu, tmp_path):
    text = faulty_text(faulty_fmu, "none", LONG)
    scenario = cases_from_text(text, tmp_path / "long.yaml")[0]
    identity = (fmu_identity("faulty_x", faulty_fmu),)
    jobs = [CaseJob(f"long {i}", scenario, RunOptions(), identity) for i in range(3)]
    stops = StopSignals()

    def report(event):
        if event.kind == "progress" and stops.received is None:
            stops.received, stops.at = signal.SIGINT, time.monotonic()

    started = time.monotonic()
    outcomes = run_cases(jobs, cluster, stops, report)
    assert time.monotonic() - started < 30
    assert [o.key for o in outcomes] == ["long 0", "long 1"]          # the third never started
    for outcome in outcomes:
        assert outcome.status in ("partial", "not run")
        assert outcome.reason.startswith(REASONS[signal.SIGINT])


@pytest.mark.slow
def test_one_case_server_per_worker_forks_its_cases_and_outlives_a_case_killed_from_outside(faulty_fmu, tmp_path):
    """Two cases on one worker: the first is a child of the worker's case server, killed as the OOM killer would;
    the same server, still alive, runs the second."""
    import psutil

    identity = (fmu_identity("faulty_x", faulty_fmu),)
    jobs = [CaseJob(name, cases_from_text(faulty_text(faulty_fmu, "none", duration), tmp_path / f"{name}.yaml")[0],
                    RunOptions(), identity) for name, duration in (("long", LONG), ("short", 0.2))]
    killed = []

    def report(event):
        if event.kind == "progress" and event.key == "long" and not killed:
            [case] = psutil.Process(server).children()
            case.kill()
            killed.append(case.pid)

    with DaskBackend("local", 1) as one, StopSignals() as stops:
        [server] = one._client.run(start_case_server).values()      # started by the backend, before any case
        outcomes = run_cases(jobs, one, stops, report)
        assert list(one._client.run(start_case_server).values()) == [server]
        assert psutil.Process(server).children() == []               # every case reaped
        loaded = Path(f"/proc/{server}/maps").read_text()           # what it imported before its first case
        assert all(f"/{library}" in loaded for library in ("pandas/_libs/", "pyarrow/", "matplotlib/ft2font")), \
            "the server did not import the writers and pyplot for its cases"
    assert len(killed) == 1 and killed[0] != server
    assert [(o.key, o.status, o.reason) for o in outcomes] == [
        ("long", "partial", "the case's process was killed by SIGKILL before it reported an outcome"),
        ("short", "complete", None)]
    assert outcomes[1].rows == 21


@pytest.mark.slow
def test_a_running_scheduler_is_used_with_the_workers_it_has(cluster, faulty_fmu, tmp_path):
    address = cluster._cluster.scheduler_address
    scenario = cases_from_text(faulty_text(faulty_fmu, "none", 0.2), tmp_path / "short.yaml")[0]
    with DaskBackend(address) as remote, StopSignals() as stops:
        assert remote.workers == 2
        assert remote.describe() == f"the Dask scheduler {address} (2 worker threads)"
        assert remote.dashboard == cluster.dashboard
        [outcome] = run_cases([CaseJob("short", scenario, RunOptions(), (fmu_identity("faulty_x", faulty_fmu),))],
                              remote, stops)
    assert (outcome.status, outcome.rows, outcome.results["faulty_x.x"].iloc[-1]) == ("complete", 21,
                                                                                    pytest.approx(0.2))


@pytest.mark.parametrize("address, workers, message", [
    ("localhost", None, "--dask localhost: expected 'local' or a scheduler's address such as tcp://HOST:8786"),
    ("tcp://host:8786", 3, "--workers 3 goes with --dask local: the scheduler at tcp://host:8786 uses the workers "
                           "started for it (`dask worker tcp://host:8786`)"),
])
def test_a_bad_dask_option_is_refused_before_anything_starts(address, workers, message):
    with pytest.raises(CosimError) as error:
        DaskBackend(address, workers)
    assert str(error.value) == message


def test_a_scheduler_that_does_not_answer_is_an_error_naming_it(monkeypatch):
    # the message is the claim, not the wait: 0.2 s times out the same way as the 30 s of the product
    monkeypatch.setattr(backend_module, "CONNECT_TIMEOUT", 0.2)
    with pytest.raises(CosimError) as error, DaskBackend("tcp://127.0.0.1:9"):
        pass
    assert str(error.value).startswith("--dask tcp://127.0.0.1:9: no Dask scheduler answered: ")


def test_the_cache_keeps_each_fmu_once_by_its_sha256_and_refuses_other_bytes(tmp_path):
    data = b"an FMU's bytes"
    sha = hashlib.sha256(data).hexdigest()
    path = cached(tmp_path, sha, data)
    assert (path, path.read_bytes()) == (tmp_path / sha, data)
    written = path.stat().st_mtime_ns
    assert cached(tmp_path, sha, data) == path and path.stat().st_mtime_ns == written
    with pytest.raises(CosimError) as error:
        cached(tmp_path, "0" * 64, data)
    assert str(error.value) == f"the FMU sent as {'0' * 64} has the SHA-256 {sha}"
    assert sorted(p.name for p in tmp_path.iterdir()) == [sha]


def test_a_job_whose_fmus_differ_but_share_a_file_name_is_refused(tmp_path, faulty_fmu):
    scenario = cases_from_text(faulty_text(faulty_fmu, "none", 0.2), tmp_path / "short.yaml")[0]
    identity = fmu_identity("faulty_x", faulty_fmu)
    other = {**identity, "instance": "faulty_y", "path": "/elsewhere/" + faulty_fmu.name, "sha256": "1" * 64}
    same = CaseJob("k", scenario, RunOptions(), (identity, {**identity, "instance": "faulty_y"}))
    assert same.relocated(tmp_path).scenario.setup.instances[0].fmu == tmp_path / faulty_fmu.name
    with pytest.raises(CosimError, match="two FMUs of case k share a file name"):
        CaseJob("k", scenario, RunOptions(), (identity, other)).relocated(tmp_path)


@pytest.mark.slow
def test_cosim_run_of_a_sweep_on_a_running_scheduler_writes_the_local_pools_table(cluster, fmu_dir, tmp_path):
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text((SCENARIOS / "paper_circle.yaml").read_text().replace("duration: 10.0", "duration: 0.2")
                     + "sweep: {controller.k1: [1, 10]}\n")
    address = cluster._cluster.scheduler_address
    done = {}
    for name, option in (("local", ["--workers", "2"]), ("dask", ["--dask", address])):
        done[name] = warm_command.run(["run", str(sweep), "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / name),
                                       "--no-figures", *option], cwd=tmp_path, timeout=300)
        assert done[name].returncode == 0, done[name].stderr
    assert re.fullmatch(rf"the cases run on the Dask scheduler {address} \(2 worker threads\); its dashboard: "
                        r"http://[\w.]+:\d+/status\n", done["dask"].stderr)
    assert not list(tmp_path.rglob("*.png"))                   # --no-figures reaches the Dask workers' cases
    tables = [pd.read_csv(tmp_path / name / "sweep.csv").drop(columns="wall_time_s") for name in ("local", "dask")]
    pd.testing.assert_frame_equal(*tables)
    assert list(tables[1]["status"]) == ["complete", "complete"]


@pytest.mark.slow
def test_the_dask_bench_measures_every_figure(fmu_dir):
    bench = load_bench("dask_studies")
    # one case per study: every figure and every line of the script run as with 8 (a case costs about a second,
    # its files and figures written, on each of the two backends)
    figures = bench.measure(str(SCENARIOS / "paper_circle.yaml"), cases=1, duration=0.01, rounds=1, fmu_dir=fmu_dir)
    json.dumps(figures, allow_nan=False)
    assert len(figures["local_pool_s"]) == len(figures["dask_s"]) == 1
    assert figures["ratio_median"] == pytest.approx(figures["dask_s"][0] / figures["local_pool_s"][0])
    assert figures["ratio_with_start_up"] == pytest.approx((figures["dask_s"][0] + figures["cluster_start_up_s"])
                                                           / figures["local_pool_s"][0])
    assert figures["met"] == (figures["ratio_median"] <= 1.2) and figures["cluster_start_up_s"] > 0


@pytest.mark.slow
def test_ctrl_c_to_the_terminals_group_stops_the_cases_of_a_local_cluster_and_leaves_no_process(faulty_fmu, tmp_path):
    """The workers left the terminal's process group: the command alone gets the SIGINT and stops the cases."""
    (tmp_path / "long.yaml").write_text(faulty_text(faulty_fmu, "none", LONG)
                                        + f"sweep: {{duration: [{LONG:g}, {LONG + 1:g}]}}\n")
    command = subprocess.Popen([sys.executable, "-m", "cosim", "run", "long.yaml", "--out", "out", "--dask", "local"],
                               cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True, env={**os.environ, "TMPDIR": str(tmp_path)})
    deadline = time.monotonic() + 120
    while not _stepped(tmp_path):         # the workers' folders are under TMPDIR; its row at t0 alone: not run yet
        assert time.monotonic() < deadline and command.poll() is None
        time.sleep(0.05)
    os.killpg(command.pid, signal.SIGINT)                      # as a terminal's Ctrl-C does
    stdout, stderr = command.communicate(timeout=60)
    assert command.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert re.search(r"error: faulty_none\[duration=2000[01]\]: run is PARTIAL: interrupted by the user \(SIGINT\) at "
                     r"t = [\d.]+ s", stderr)
    assert "wrote out/sweep.csv" in stdout
    deadline = time.monotonic() + 1.0      # the processes left get 1 s to end; polled, so none left is seen at once
    while (left := _running_in_session(command.pid)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert left == []
    # the workers' files were in a folder of the command's under TMPDIR, removed with the cluster: none in the cwd
    assert not (tmp_path / "dask-scratch-space").exists() and not list(tmp_path.glob("cosim_dask_*"))


def _stepped(folder: Path) -> bool:
    """Whether a case under ``folder`` has recorded a row after its first step.  A block read while its header is
    written, or a case folder removed during the walk, is taken as not yet."""
    try:
        return any(RecordedBlock(block).rows > 1 for block in folder.rglob(".timeseries.block"))
    except (CosimError, ValueError, OSError):
        return False


def _running_in_session(leader: int) -> list[str]:
    """The processes of ``leader``'s session that still run (``ps``'s state and command line); an orphan's zombie
    runs nothing and is left out."""
    found = subprocess.run(["ps", "-o", "stat=,args=", "-s", str(leader)], capture_output=True, text=True).stdout
    return [line for line in found.splitlines() if not line.startswith("Z")]
