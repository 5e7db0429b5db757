"""``bench/suite_profile.py`` adds up py-spy's samples of every process by activity, by process and by import."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from conftest import REPO, load_bench

XDIST = 'process 1:"python -m pytest -n auto";process 2:"python -u -c import sys;exec(eval(sys.stdin.readline()))"'
CASE = 'process 3:"python -B -c from multiprocessing.forkserver import main; main(1, 2)"'
RUNNER = "pytest_runtest_call (_pytest/runner.py:170)"
IMPORT = "_find_and_load (<frozen importlib._bootstrap>:1176)"
#: py-spy's raw format: the processes (outermost first), then the frames (outermost first), then the count; a
#: command line may hold newlines, quotes and semicolons.  Each activity and each process kind has a stack here,
#: and the stacks that match several activities (an import in a figure, FMUs loaded in a step, a file written
#: in a test) say which comes first.
RAW = textwrap.dedent(f'''\
    {XDIST};{RUNNER};contour_plot (cosim/xy/plots.py:50);savefig (matplotlib/figure.py:3360) 7
    {XDIST};{RUNNER};contour_plot (cosim/xy/plots.py:50);pyplot (cosim/xy/plots.py:27);{IMPORT};<module> (matplotlib/pyplot.py:3);{IMPORT};<module> (numpy/__init__.py:1) 5
    {XDIST};{RUNNER};write_csv (cosim/atomic_files.py:60);to_numpy (pandas/core/frame.py:1) 4
    {XDIST};{RUNNER};test_it (tests/test_a.py:3) 6
    {XDIST};main (cosim/cli.py:3);{IMPORT};_call_with_frames_removed (<frozen importlib._bootstrap>:241) 8
    {CASE};case_process (cosim/processes/local_pool.py:127);solve (cosim/xy/monolithic.py:345);rk_step (scipy/integrate/_ivp/rk.py:14) 11
    {CASE};_run (cosim/master/execution.py:300);instantiate (cosim/master/execution.py:90);__init__ (cosim/master/fmi/fmu_loader.py:30) 9
    {CASE};_run (cosim/master/execution.py:300);_run_block (cosim/master/kernel/steps.py:241);Connection._poll (multiprocessing/connection.py:44) 2
    process 4:"python -c
    import json, os, resource, runpy, selectors
    serve()";serve (<string>:53);EpollSelector.select (selectors.py:468) 13
    process 5:"python -m cosim run a.yaml";_run (cosim/master/execution.py:300);do_step (fmpy/fmi2.py:10) 3
    process 5:"python -m cosim run a.yaml" 2
    process 6:"python -B -c from multiprocessing.spawn import spawn_main; spawn_main(tracker_fd=5)";run (distributed/worker.py:1) 1
    process 7:"python -m cosim.processes.case_server 14";serve (cosim/processes/case_server.py:90) 1
    process 8:"/venv/bin/python /venv/bin/cosim run b.yaml";main (cosim/cli.py:10) 1
    process 9:"python -c x="a";y=1";<module> (<string>:1) 1
''')


@pytest.fixture(scope="module")
def bench():
    return load_bench("suite_profile")


def test_each_record_gives_its_processes_and_frames(bench):
    records = list(bench.samples(RAW))
    assert len(records) == 15 and sum(count for *_, count in records) == 74
    processes, frames, count = records[8]
    assert processes == ["python -c\nimport json, os, resource, runpy, selectors\nserve()"] and count == 13
    assert frames == ["serve (<string>:53)", "EpollSelector.select (selectors.py:468)"]
    assert records[0][0] == ["python -m pytest -n auto", "python -u -c import sys;exec(eval(sys.stdin.readline()))"]
    assert records[10][1] == [] and records[10][2] == 2                    # a process with no Python frame
    assert records[14][0] == ['python -c x="a";y=1'] and records[14][1] == ["<module> (<string>:1)"]


def test_the_samples_are_added_up_by_activity_process_and_import(bench):
    figures = bench.summary(RAW, rate=10.0)
    assert figures["sampled_s"] == 7.4
    assert figures["activity"] == {"importing": 1.3, "waiting": 1.5, "solving the monolithic model": 1.1,
                                   "loading FMUs": 0.9, "drawing figures": 0.7, "the tests' own code": 0.6,
                                   "writing files": 0.4, "stepping": 0.3, "no Python frame": 0.2, "other": 0.4}
    assert figures["process"] == {"a pytest-xdist worker": 3.0, "a study's case (forkserver)": 2.2,
                                  "a warm command (tests/warm_command.py)": 1.3, "python -m cosim": 0.5,
                                  "a Dask worker": 0.1, "a Dask case server and its cases": 0.1,
                                  "the cosim console script": 0.1, 'python -c x="a";y=1': 0.1}
    # the innermost module being imported: numpy's own code; an import with no module frame yet is "?"
    assert figures["imports"] == {"?": 0.8, "numpy": 0.5}


@pytest.mark.slow
def test_a_profiled_command_shows_its_import_its_work_and_its_exit_code(tmp_path):
    """py-spy on a command that imports scipy's integrators (0.14 to 0.6 s, as warm as the disk cache is), computes for
    0.8 s and exits with 3."""
    script = textwrap.dedent("""
        import time
        import scipy.integrate
        def work():
            end = time.process_time() + 0.8
            while time.process_time() < end:
                pass
        work()
        raise SystemExit(3)
    """)
    done = subprocess.run([sys.executable, str(REPO / "bench" / "suite_profile.py"), "--out", str(tmp_path),
                           "--rate", "200", "--", sys.executable, "-c", script],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 3, done.stdout + done.stderr                    # the command's, not py-spy's
    figures = json.loads((tmp_path / "suite_profile.json").read_text())
    assert figures["exit_code"] == 3 and figures["interrupted"] is False
    # 12 and 8 samples at 200 Hz: at 50 Hz a warm import of 0.1 s was missed in about one run in eight
    assert figures["activity"]["importing"] > 0.06 and figures["imports"].get("scipy", 0) > 0.04
    # work() is none of the named activities; a thread waiting for the CPU is sampled too, so the bound is loose
    assert 0.5 < figures["activity"]["other"] < 10
    assert "by activity:" in done.stdout and "importing, by package:" in done.stdout


def test_a_command_that_cannot_start_is_one_line_and_exit_2(tmp_path):
    done = subprocess.run([sys.executable, str(REPO / "bench" / "suite_profile.py"), "--out", str(tmp_path), "--",
                           str(tmp_path / "no_such_command")], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and done.stderr.startswith("error: cannot run ") and "Traceback" not in done.stderr
    assert not (tmp_path / "suite_profile.json").exists()


@pytest.mark.slow
def test_an_earlier_run_s_samples_are_not_taken_for_this_one_s(tmp_path):
    """A command too short to be sampled: whatever py-spy leaves, the 100 s of an earlier raw file are gone."""
    (tmp_path / "suite_profile.raw").write_text('process 1:"python";old (a.py:1) 4000\n')
    done = subprocess.run([sys.executable, str(REPO / "bench" / "suite_profile.py"), "--out", str(tmp_path), "--",
                           sys.executable, "-c", "pass"], capture_output=True, text=True, timeout=60)
    if done.returncode == 0:
        assert json.loads((tmp_path / "suite_profile.json").read_text())["sampled_s"] < 50
    else:
        assert done.returncode == 2 and "no samples" in done.stderr and "Traceback" not in done.stderr
    raw = tmp_path / "suite_profile.raw"
    assert not raw.exists() or "old (a.py:1)" not in raw.read_text(errors="replace")


@pytest.mark.slow
def test_ctrl_c_keeps_the_samples_up_to_it_marked_interrupted(tmp_path):
    """SIGINT to the terminal's group (the script, py-spy and the command): the command ends, py-spy writes what
    it sampled, the script sums it up and exits with 130."""
    script = "import time\nend = time.process_time() + 30\nwhile time.process_time() < end:\n    pass\n"
    process = subprocess.Popen([sys.executable, str(REPO / "bench" / "suite_profile.py"), "--out", str(tmp_path),
                                "--rate", "200", "--", sys.executable, "-c", script], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(2.0)
    os.killpg(process.pid, signal.SIGINT)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130, out + err
    figures = json.loads((tmp_path / "suite_profile.json").read_text())
    # py-spy kills the wrapper as it leaves: the command's end is waited for by the script, which it was handed to
    assert figures["interrupted"] is True and figures["exit_code"] not in (None, 0) and 0.5 < figures["sampled_s"] < 5
    assert "interrupted" in out and "suite_profile.py" not in err        # the command's own traceback only
