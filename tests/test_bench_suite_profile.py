"""``bench/suite_profile.py`` adds up py-spy's samples of every process by activity, by process and by import."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest
from conftest import REPO, load_bench

#: py-spy's raw format: the processes (outermost first), then the frames (outermost first), then the count; a
#: command line may hold newlines
RAW = textwrap.dedent('''\
    process 1:"python -m pytest -n auto";process 2:"python -u -c import sys;exec(eval(sys.stdin.readline()))";test_x (tests/test_a.py:3);contour_plot (cosim/xy/plots.py:50);savefig (matplotlib/figure.py:3360) 7
    process 1:"python -m pytest -n auto";process 2:"python -u -c import sys;exec(eval(sys.stdin.readline()))";contour_plot (cosim/xy/plots.py:50);pyplot (cosim/xy/plots.py:27);_find_and_load (<frozen importlib._bootstrap>:1176);<module> (matplotlib/pyplot.py:3);_find_and_load (<frozen importlib._bootstrap>:1176);<module> (numpy/__init__.py:1) 5
    process 1:"python -m pytest -n auto";process 3:"python -B -c from multiprocessing.forkserver import main; main(1, 2)";case_process (cosim/studies/local_pool.py:127);solve (cosim/xy/monolithic.py:345);rk_step (scipy/integrate/_ivp/rk.py:14) 11
    process 4:"python -c
    import json, os, resource, runpy, selectors
    serve()";serve (<string>:53);EpollSelector.select (selectors.py:468) 13
    process 5:"python -m cosim run a.yaml";_run (cosim/master/execution.py:300);do_step (fmpy/fmi2.py:10) 3
    process 5:"python -m cosim run a.yaml" 2
    process 5:"python -m cosim run a.yaml";main (cosim/cli.py:10);parse (argparse.py:5) 1
''')


@pytest.fixture(scope="module")
def bench():
    return load_bench("suite_profile")


def test_the_samples_are_added_up_by_activity_process_and_import(bench):
    figures = bench.summary(RAW, rate=10.0)
    assert figures["sampled_s"] == 4.2
    assert figures["activity"] == {"waiting": 1.3, "solving the monolithic model": 1.1, "drawing figures": 0.7,
                                   "importing": 0.5, "stepping": 0.3, "no Python frame": 0.2, "other": 0.1}
    assert figures["process"] == {"a warm command (tests/warm_command.py)": 1.3, "a pytest-xdist worker": 1.2,
                                  "a study's case (forkserver)": 1.1, "python -m cosim": 0.6}
    assert figures["imports"] == {"numpy": 0.5}              # the innermost import: numpy's own module code


@pytest.mark.slow
def test_a_profiled_command_shows_its_import_and_its_work(tmp_path):
    """py-spy on a command that imports scipy's integrators (about 0.6 s), computes for 0.8 s and exits with 3."""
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
                           "--rate", "50", "--", sys.executable, "-c", script],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 3, done.stdout + done.stderr                    # the command's, not py-spy's
    figures = json.loads((tmp_path / "suite_profile.json").read_text())
    assert figures["exit_code"] == 3 and (tmp_path / "suite_profile.raw").stat().st_size > 0
    assert figures["activity"]["importing"] > 0.2 and figures["imports"]["scipy"] > 0.1
    assert 0.5 < figures["activity"]["other"] < 1.2            # work() is none of the named activities
    assert "by activity:" in done.stdout and "importing, by package:" in done.stdout
