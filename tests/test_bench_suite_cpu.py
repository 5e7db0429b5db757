"""``bench/suite_cpu.py`` counts the CPU time of the processes its command leaves behind, as `time` does not."""
from __future__ import annotations

import re
import subprocess
import sys
import textwrap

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
