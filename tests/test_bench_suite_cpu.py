"""``bench/suite_cpu.py`` counts the CPU time of the processes its command leaves behind, as `time` does not."""
from __future__ import annotations

import re
import subprocess
import sys
import textwrap

import pytest
from conftest import REPO

#: a command that leaves an orphan behind: it forks a child that burns 1 s of CPU after the command has ended
ORPHAN_MAKER = textwrap.dedent("""
    import os, time
    if os.fork() == 0:
        time.sleep(0.2)                         # the command has ended by now: this is an orphan
        end = time.process_time() + 1.0
        while time.process_time() < end:
            pass
        os._exit(0)
""")


def test_the_cpu_of_an_orphan_is_counted_after_its_command_ended():
    done = subprocess.run([sys.executable, str(REPO / "bench" / "suite_cpu.py"), sys.executable, "-c", ORPHAN_MAKER],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    wall, cpu = (float(x) for x in re.match(r"wall ([\d.]+) s, CPU ([\d.]+) s", done.stderr).groups())
    assert wall < 1.0 <= cpu, done.stderr          # the command ended at once; the orphan's CPU is in the sum


@pytest.mark.slow
def test_per_file_gives_each_file_its_own_cpu_orphans_included(tmp_path):
    """Two test files alone: the one whose test leaves an orphan burning 3 s of CPU gets those 3 s, the other, run
    after it, not (a sum since the start would give it them too).  pytest's own start took 1.9 s in one file and
    2.6 s in the other of one loaded run: the margin of 1.5 s is over that spread."""
    (tmp_path / "test_burns.py").write_text("def test_it():\n" + textwrap.indent(
        ORPHAN_MAKER.replace("1.0", "3.0"), "    "))
    (tmp_path / "test_idle.py").write_text("def test_it():\n    pass\n")
    done = subprocess.run([sys.executable, str(REPO / "bench" / "suite_cpu.py"), "--per-file", "test_burns.py",
                           "test_idle.py"], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    cpu = {name: float(value) for name, value in re.findall(r"^(test_\w+\.py): wall [\d.]+ s, CPU ([\d.]+) s, exit "
                                                             r"code 0$", done.stdout, flags=re.M)}
    assert set(cpu) == {"test_idle.py", "test_burns.py"} and cpu["test_burns.py"] - cpu["test_idle.py"] > 1.5, cpu
    table = done.stdout[done.stdout.index("by CPU:"):].splitlines()[1:]
    assert [line.split()[-1] for line in table] == ["test_burns.py", "test_idle.py"]           # the largest first
