"""A results folder holds exactly one run: `cosim run` replaces it as a whole, refuses what is not a run, locks it.

Each test runs the command line as a user does (forked warm: ``warm_command.py``), with a TMPDIR of its own, and
checks the exit code, the exact message, the files left and that no
temporary folder (``.X.new-*``, ``.X.old-*``, ``cosim_*``) is left behind.
A full disk is a file size limit (``RLIMIT_FSIZE``: Python ignores SIGXFSZ,
so a write fails with EFBIG as it would with ENOSPC).
"""
from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import pandas as pd
import pytest
from conftest import SCENARIOS
from test_supervised_run import faulty_scenario, run_json, wait_for_block
from warm_command import cosim, start

from cosim.scenario.sweep_cases import load_cases

PAPER_FILES = ["axes.png", "contour.png", "metrics.json", "run.json", "timeseries.csv", "timeseries.parquet"]
#: a file of an earlier run: a folder with run.json is a run, replaced as a whole, so this must go with it
OLD_MARK = "from_the_old_run.txt"


@pytest.fixture
def tmpdir_(tmp_path) -> Path:
    folder = tmp_path / "tmp"
    folder.mkdir()
    return folder


def paper_run(out: Path, fmu_dir: Path, tmpdir: Path, scenario: str = "paper_circle.yaml", duration: str = "0.05",
              *options: str, **kwargs) -> subprocess.CompletedProcess:
    return cosim("run", str(SCENARIOS / scenario), "--duration", duration, "--fmu-dir", str(fmu_dir),
                 "--out", str(out), *options, tmpdir=tmpdir, **kwargs)


def names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def fingerprint(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def assert_no_leftovers(out: Path, tmpdir: Path) -> None:
    assert sorted(p.name for p in out.parent.glob(f".{out.name}.*-*")) == []
    assert list(tmpdir.iterdir()) == []


def custom_pid_scenario(tmp_path: Path, fmu_dir: Path) -> Path:
    """custom_pid_system.yaml with its FMUs taken from the session's build."""
    path = tmp_path / "custom_pid_system.yaml"
    path.write_text((SCENARIOS / "custom_pid_system.yaml").read_text().replace("../build/fmus/", f"{fmu_dir}/"))
    return path


# -- (a) a rerun leaves no file of the old run --------------------------------------------------------------------

@pytest.mark.slow
def test_a_custom_system_run_into_a_paper_runs_folder_leaves_none_of_its_files(fmu_dir, tmp_path, tmpdir_):
    out = tmp_path / "out"
    assert paper_run(out, fmu_dir, tmpdir_).returncode == 0
    assert names(out) == PAPER_FILES
    (out / OLD_MARK).write_text("an earlier run's file\n")
    done = cosim("run", str(custom_pid_scenario(tmp_path, fmu_dir)), "--duration", "0.05", "--out", str(out),
                 tmpdir=tmpdir_)
    assert done.returncode == 0, done.stderr
    assert names(out) == ["run.json", "timeseries.csv", "timeseries.parquet"]          # no metrics.json, no plots, no mark
    assert run_json(out)["name"] == "custom_pid_system" and run_json(out)["status"] == "complete"
    assert "pid_x.integral" in pd.read_csv(out / "timeseries.csv").columns
    assert_no_leftovers(out, tmpdir_)


@pytest.mark.slow
def test_a_fixed_step_run_after_an_error_controlled_one_leaves_no_steps_csv(fmu_dir, tmp_path, tmpdir_):
    out = tmp_path / "out"
    done = paper_run(out, fmu_dir, tmpdir_, "circle_error_controlled.yaml")
    assert done.returncode == 0, done.stderr
    assert "steps.csv" in names(out)
    done = paper_run(out, fmu_dir, tmpdir_)
    assert done.returncode == 0, done.stderr
    assert names(out) == PAPER_FILES and run_json(out)["name"] == "paper_circle"
    assert_no_leftovers(out, tmpdir_)


# -- (b) a folder that is not a run is refused, unless --overwrite ---------------------------------------------------

def not_a_run(tmp_path: Path) -> Path:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my own notes\n")
    (out / "data").mkdir()
    (out / "data" / "table.csv").write_text("a,b\n1,2\n")
    return out


def start_up() -> float:
    """The wall time of `cosim run --help` (forked warm, as the tests' commands) on this machine now: the parser
    (the machine may be loaded, so "within a second" is measured from what a command costs here anyway).  Measured
    before the command timed: the first warm command of a test process starts the zygote (about 2 s), so a test run
    alone would time that start too, here and in the command (the first call starts it, untimed)."""
    assert cosim("run", "--help", tmpdir=Path(tempfile.gettempdir())).returncode == 0       # the zygote started
    started = time.monotonic()
    assert cosim("run", "--help", tmpdir=Path(tempfile.gettempdir())).returncode == 0
    return time.monotonic() - started


def test_a_folder_holding_other_files_is_refused_and_left_as_it_was(fmu_dir, tmp_path, tmpdir_):
    out = not_a_run(tmp_path)
    before = fingerprint(out)
    budget = start_up() + 1.0
    started = time.monotonic()
    done = paper_run(out, fmu_dir, tmpdir_)
    assert time.monotonic() - started < budget
    assert done.returncode == 2
    assert done.stderr == (f"error: --out {out}: holds files that are not a cosim run (no run.json); nothing was "
                           f"touched: give --overwrite to replace it, or choose another --out\n")
    assert fingerprint(out) == before and names(tmp_path) == ["mine", "tmp"]      # not even a lock file
    assert_no_leftovers(out, tmpdir_)


@pytest.mark.slow
def test_overwrite_replaces_a_folder_holding_other_files(fmu_dir, tmp_path, tmpdir_):
    out = not_a_run(tmp_path)
    done = paper_run(out, fmu_dir, tmpdir_, "paper_circle.yaml", "0.05", "--overwrite")
    assert done.returncode == 0, done.stderr
    assert names(out) == PAPER_FILES
    assert_no_leftovers(out, tmpdir_)


# -- (c) a bad --out is found within a second, before any FMU is loaded --------------------------------------------

def test_an_existing_file_as_out_is_refused_within_a_second(fmu_dir, tmp_path, tmpdir_):
    out = tmp_path / "results.csv"
    out.write_text("time\n0\n")
    budget = start_up() + 1.0
    started = time.monotonic()
    done = paper_run(out, fmu_dir, tmpdir_)
    assert time.monotonic() - started < budget     # well before any FMU would be loaded
    assert done.returncode == 2
    assert done.stderr == f"error: --out {out}: is a file; expected a folder (a new one, or an earlier cosim run's)\n"
    assert out.read_text() == "time\n0\n" and names(tmp_path) == ["results.csv", "tmp"]
    assert list(tmpdir_.iterdir()) == []              # no FMU was extracted


@pytest.fixture
def read_only(tmp_path) -> Path:
    """A folder nobody may write into: root ignores chmod, so it is made immutable (chattr +i) for root."""
    folder = tmp_path / "locked"
    folder.mkdir()
    if os.geteuid() == 0:
        made = subprocess.run(["chattr", "+i", str(folder)], capture_output=True)
        if made.returncode != 0:
            pytest.skip(f"running as root and chattr +i does not work here: {made.stderr.decode().strip()}")
        yield folder
        subprocess.run(["chattr", "-i", str(folder)], check=True)
    else:
        folder.chmod(0o555)
        yield folder
        folder.chmod(0o755)


def test_a_read_only_parent_is_refused_within_a_second(fmu_dir, read_only, tmpdir_):
    out = read_only / "run"
    budget = start_up() + 1.0
    started = time.monotonic()
    done = paper_run(out, fmu_dir, tmpdir_)
    assert time.monotonic() - started < budget
    assert done.returncode == 2
    assert done.stderr == f"error: --out {out}: {read_only} is not writable\n"
    assert list(read_only.iterdir()) == [] and list(tmpdir_.iterdir()) == []


# -- (d) a second run into a folder that a run is writing is refused -------------------------------------------------

@pytest.mark.slow
def test_a_second_run_into_the_same_folder_is_refused_while_the_first_runs(faulty_fmu, tmp_path, tmpdir_):
    out = tmp_path / "out"
    # the first run must outlast the second command's start-up, several seconds on a loaded machine
    scenario = faulty_scenario(tmp_path, faulty_fmu, "sleep", seconds=3.0 + 2.0 * start_up())
    first = start(["run", str(scenario), "--out", str(out)], tmpdir_)
    wait_for_block(out, first)
    second = cosim("run", str(scenario), "--out", str(out), tmpdir=tmpdir_)
    assert second.returncode == 2
    assert second.stderr == (f"error: --out {out}: another cosim run is writing into it (lock "
                             f"{tmp_path / '.out.lock'}); wait for it or choose another --out\n")
    assert first.poll() is None                           # the first run goes on, and ends complete
    _, stderr = first.communicate(timeout=60)
    assert first.returncode == 0, stderr
    assert run_json(out)["status"] == "complete" and len(pd.read_csv(out / "timeseries.csv")) == 21
    assert_no_leftovers(out, tmpdir_)


# -- (e) a partial run replaces a complete one -----------------------------------------------------------------------

@pytest.mark.slow
def test_a_partial_run_replaces_a_complete_run_as_a_whole(faulty_fmu, tmp_path, tmpdir_):
    out = tmp_path / "out"
    done = cosim("run", str(faulty_scenario(tmp_path, faulty_fmu, "none")), "--out", str(out), "--fmi-log",
                 tmpdir=tmpdir_)
    assert done.returncode == 0 and run_json(out)["status"] == "complete"
    assert names(out) == ["fmu.log", "run.json", "timeseries.csv", "timeseries.parquet"]         # --fmi-log: every call is logged
    (out / OLD_MARK).write_text("an earlier run's file\n")
    done = cosim("run", str(faulty_scenario(tmp_path, faulty_fmu, "segfault")), "--out", str(out), tmpdir=tmpdir_)
    assert done.returncode == 3
    assert done.stderr == ("error: run is PARTIAL: instance faulty_x crashed (SIGSEGV) in fmi2DoStep at "
                           "t = 0.05 s\n")
    assert names(out) == ["run.json", "timeseries.csv", "timeseries.parquet"]                    # no old fmu.log, no mark
    assert run_json(out)["status"] == "partial" and len(pd.read_csv(out / "timeseries.csv")) == 6
    assert_no_leftovers(out, tmpdir_)


# -- (f) a sweep's folder is one run ---------------------------------------------------------------------------------

@pytest.mark.slow
def test_a_sweep_into_another_sweeps_folder_keeps_only_its_own_cases(fmu_dir, tmp_path, tmpdir_):
    out = tmp_path / "out"
    done = paper_run(out, fmu_dir, tmpdir_, "pid_vs_fuzzy.yaml")
    assert done.returncode == 0, done.stderr
    old_cases = [case.name for case in load_cases(SCENARIOS / "pid_vs_fuzzy.yaml")]
    assert names(out) == sorted([*old_cases, "run.json", "sweep.csv", "sweep.parquet"])
    # another sweep, of three cases (sweep_gains.yaml's 8 showed the same at twice the cost): none of the first's
    sweep = tmp_path / "sweep_k1.yaml"
    text = (SCENARIOS / "sweep_gains.yaml").read_text()
    sweep.write_text(text[:text.index("\nsweep:") + 1].replace("name: sweep_gains", "name: sweep_k1")
                     + "sweep:\n  controller.k1: [1, 5, 10]\n")
    done = cosim("run", str(sweep), "--duration", "0.05", "--fmu-dir", str(fmu_dir), "--out", str(out), "--no-figures",
                 tmpdir=tmpdir_)
    assert done.returncode == 0, done.stderr
    cases = [case.name for case in load_cases(sweep)]
    assert len(cases) == 3 and not set(cases) & set(old_cases)
    assert names(out) == sorted([*cases, "run.json", "sweep.csv", "sweep.parquet"])
    assert len(pd.read_csv(out / "sweep.csv")) == 3
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "complete" and "sweep_k1.yaml" in json.dumps(record)
    assert all(run_json(out / case)["status"] == "complete" for case in cases)
    assert_no_leftovers(out, tmpdir_)


# -- (g) what a killed supervisor left is removed by the next run ------------------------------------------------------

def children(pid: int) -> list[int]:
    return [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]


@pytest.mark.slow
def test_the_next_run_removes_the_folders_of_a_killed_supervisor(faulty_fmu, tmp_path, tmpdir_):
    out = tmp_path / "out"
    scenario = faulty_scenario(tmp_path, faulty_fmu, "hang")
    process = start(["run", str(scenario), "--out", str(out)], tmpdir_)
    wait_for_block(out, process)
    (worker,) = children(process.pid)
    process.kill()                                     # SIGKILL: nothing of the supervisor runs
    os.killpg(worker, signal.SIGKILL)                  # the worker leads its own process group (and holds the pipes)
    process.communicate(timeout=30)
    left = list(tmp_path.glob(".out.new-*"))
    assert len(left) == 1 and (left[0] / ".timeseries.block").is_file() and not out.exists()
    done = cosim("run", str(faulty_scenario(tmp_path, faulty_fmu, "none")), "--out", str(out), tmpdir=tmpdir_)
    assert done.returncode == 0, done.stderr
    assert names(out) == ["run.json", "timeseries.csv", "timeseries.parquet"] and run_json(out)["status"] == "complete"
    assert sorted(p.name for p in tmp_path.glob(".out.*-*")) == []
    # (the killed supervisor's cosim_worker_* folder in TMPDIR stays: no process of that run is left to remove it)


# -- a full disk ---------------------------------------------------------------------------------------------------

#: paper_circle for 2 s: a block of 1.0 MiB for its rows, a 2.2 MB timeseries.csv; the FMU's library is 0.35 MB
FULL_DISK = {
    "the rows' block": (600_000, "error: {scenario}: cannot reserve 1.0 MiB for the results in {out}: "
                                 "File too large; nothing was written"),
    "timeseries.csv": (1_500_000, "error: cannot write the results in {out}: File too large; nothing was written"),
}


@pytest.mark.slow
@pytest.mark.parametrize("earlier", [False, True], ids=["new folder", "over an earlier run"])
@pytest.mark.parametrize("what", FULL_DISK)
def test_a_disk_that_fills_gives_exit_3_one_line_and_no_file_claiming_complete(fmu_dir, tmp_path, tmpdir_, what,
                                                                               earlier):
    limit, message = FULL_DISK[what]
    out = tmp_path / "out"
    if earlier:
        assert paper_run(out, fmu_dir, tmpdir_).returncode == 0
        message += ", the earlier run there is as it was"
    before = fingerprint(out) if earlier else None
    done = paper_run(out, fmu_dir, tmpdir_, "paper_circle.yaml", "2", limits={"RLIMIT_FSIZE": limit})
    assert done.returncode == 3, done.stderr
    assert done.stderr == message.format(scenario=SCENARIOS / "paper_circle.yaml", out=out) + "\n"
    if earlier:
        assert fingerprint(out) == before               # the earlier run, untouched
    else:
        assert not out.exists()
    assert_no_leftovers(out, tmpdir_)
