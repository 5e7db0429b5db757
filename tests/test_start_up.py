"""A run's steps start without pandas, pyarrow, matplotlib or scipy (about 0.9 s of imports; issue 12's start-up).

`cosim check` imports none of them, and neither does the supervised worker of `cosim run` in its whole life: the
command imports what reading the rows and writing the files need while the worker steps.  Each command runs in a
fresh interpreter under an audit hook that logs, by process, every import of those packages.
"""
from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import SCENARIOS

LATE = ("pandas", "pyarrow", "matplotlib", "scipy")

#: argv: the log file, then the command's arguments; the command runs as `python -m cosim` runs it
HOOKED = f"""
import os, sys
command, forks = os.getpid(), 0

log, sys.argv = sys.argv[1], ["cosim", *sys.argv[2:]]

def hook(event, args):
    global forks
    if event == "os.fork" and os.getpid() == command:       # raised before the fork: the child sees its number
        forks += 1
    if event == "import" and args[0].split(".")[0] in {LATE!r}:
        with open(log, "a") as file:
            process = "command" if os.getpid() == command else f"fork{{forks}}"
            file.write(f"{{process}} {{forks}} {{args[0]}}\\n")

sys.addaudithook(hook)
import runpy
runpy.run_module("cosim", run_name="__main__")
"""


def late_imports(tmp_path, *args: str) -> dict[str, set[str]]:
    """The packages of LATE that each process of ``cosim ARGS`` imported: ``command``, ``command before a fork``
    (what it imported before it forked anything: `cosim run` forks its worker first), and ``forkN`` for its N-th
    forked child (the worker, then the child that draws the figures)."""
    log = tmp_path / "imports.log"
    done = subprocess.run([sys.executable, "-c", HOOKED, str(log), *args], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    seen: dict[str, set[str]] = {"command": set(), "command before a fork": set()}
    for line in (log.read_text().splitlines() if log.exists() else []):
        process, forks, module = line.split()
        seen.setdefault(process, set()).add(module.split(".")[0])
        if process == "command" and forks == "0":
            seen["command before a fork"].add(module.split(".")[0])
    return seen


@pytest.mark.slow
def test_the_hook_sees_an_import(tmp_path):
    """The probe itself: a command that imports pandas (writing a run's files) is seen doing it."""
    seen = late_imports(tmp_path, "schema")
    assert seen["command"] == set()                  # the JSON Schema needs none of them
    seen = late_imports(tmp_path, "run", str(SCENARIOS / "paper_circle.yaml"), "--duration", "0.0002",
                        "--out", str(tmp_path / "one"), "--monolithic")
    assert "pandas" in seen["command"] and "scipy" in seen["command"]


def test_cosim_check_imports_none_of_them(tmp_path, fmu_dir):
    seen = late_imports(tmp_path, "check", str(SCENARIOS / "paper_circle.yaml"), "--fmu-dir", str(fmu_dir))
    assert seen == {"command": set(), "command before a fork": set()}


@pytest.mark.slow
@pytest.mark.parametrize("name, duration", [("paper_circle", "0.01"),
                                            ("circle_error_controlled", "0.005")])     # its worker sends a step log
def test_the_worker_of_cosim_run_steps_without_them_and_the_command_imports_them(tmp_path, fmu_dir, name, duration):
    seen = late_imports(tmp_path, "run", str(SCENARIOS / f"{name}.yaml"), "--duration", duration,
                        "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "run"))
    assert seen["command before a fork"] == set(), seen       # the worker forked (and stepping) before any
    assert "fork1" not in seen, seen                   # the worker: none of them, in its whole life
    assert {"pandas", "pyarrow", "matplotlib"} <= seen["command"] and "scipy" not in seen["command"]
    assert (tmp_path / "run" / "timeseries.parquet").is_file()
    assert (tmp_path / "run" / "steps.csv").is_file() == (name == "circle_error_controlled")
