"""The tests' warm commands (``warm_command.py``) behave as `python -m cosim` does: same exit code, output, files."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import warm_command
from conftest import SCENARIOS


def cold(args: list[str], **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, timeout=120,
                          **kwargs)


@pytest.mark.parametrize("args", [["--version"], ["run", "no_such.yaml"], ["run", "--duration", "-1", "x.yaml"],
                                  ["compare", str(SCENARIOS / "paper_circle.yaml"), "--steps", "abc"]],
                         ids=["version", "missing file", "bad option", "bad compare option"])
def test_a_warm_command_says_and_returns_what_a_cold_one_does(args, tmp_path):
    warm, started = warm_command.run(args, cwd=tmp_path), cold(args, cwd=tmp_path)
    assert (warm.returncode, warm.stdout, warm.stderr) == (started.returncode, started.stdout, started.stderr)


@pytest.mark.slow
def test_a_warm_run_writes_the_same_files_with_the_same_bytes_in_its_own_tmpdir(fmu_dir, tmp_path):
    runs = {}
    for name, command in (("warm", warm_command.run), ("cold", cold)):
        tmpdir = tmp_path / f"tmp_{name}"
        tmpdir.mkdir()
        out = tmp_path / name
        args = ["run", str(SCENARIOS / "paper_circle.yaml"), "--duration", "0.02", "--fmu-dir", str(fmu_dir),
                "--out", str(out)]
        done = command(args, env={**os.environ, "TMPDIR": str(tmpdir)})
        assert done.returncode == 0 and done.stderr == "", done.stderr
        said = re.sub(r"[0-9.]+ s wall time", "WALL s wall time", done.stdout.replace(str(out), "OUT"))
        runs[name] = (said, sorted(p.name for p in out.iterdir()),
                      (out / "timeseries.csv").read_bytes(), sorted(tmpdir.iterdir()))
    assert runs["warm"] == runs["cold"]
    assert runs["warm"][3] == []                       # its temporary folders went to its TMPDIR and were removed


def test_a_warm_command_is_a_process_that_a_signal_ends_as_it_ends_a_cold_one(tmp_path):
    """`cosim build-fmus` has no supervised worker: the command line's own handler answers SIGTERM."""
    command = warm_command.WarmCommand(["build-fmus", "--dest", str(tmp_path / "fmus")])
    deadline = time.monotonic() + 30
    while not (tmp_path / "fmus").exists() and time.monotonic() < deadline:      # building by now
        time.sleep(0.01)
    assert command.poll() is None
    command.send_signal(signal.SIGTERM)
    assert command.communicate(timeout=30) == ("", "stopped (SIGTERM)\n") and command.returncode == 143


@pytest.mark.slow
def test_a_warm_command_makes_its_temporary_folders_in_its_own_tmpdir(faulty_fmu, tmp_path):
    from test_supervised_run import faulty_scenario

    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    command = warm_command.start(["run", str(faulty_scenario(tmp_path, faulty_fmu, "sleep", seconds=1.0)), "--out",
                                  str(tmp_path / "out")], tmpdir)
    seen = []
    while command.poll() is None and not seen:
        seen = list(tmpdir.iterdir())                  # the FMUs' extraction, the worker's folder
        time.sleep(0.01)
    _, stderr = command.communicate(timeout=60)
    assert command.returncode == 0, stderr
    assert seen and list(tmpdir.iterdir()) == []


def test_a_killed_warm_command_is_minus_the_signal_and_a_signal_after_its_end_is_nothing(tmp_path):
    """``Popen``'s conventions: returncode -9 for SIGKILL; ``send_signal`` to an ended command does nothing."""
    command = warm_command.WarmCommand(["build-fmus", "--dest", str(tmp_path / "fmus")])
    command.kill()
    assert command.wait(timeout=30) == -signal.SIGKILL
    command.send_signal(signal.SIGTERM)
    assert command.communicate(timeout=30) == ("", "") and command.returncode == -signal.SIGKILL


def test_a_test_that_drops_its_command_leaves_the_zygote_serving_the_others(tmp_path):
    """A test that fails or times out drops its command unread: the zygote goes on for the next tests'."""
    dropped = warm_command.WarmCommand(["build-fmus", "--dest", str(tmp_path / "fmus")])
    zygote = warm_command._zygote[0]
    dropped._connection.close()                        # as if the test had gone before the command ended
    dropped.close()
    assert warm_command.run(["--version"], timeout=30).returncode == 0
    deadline = time.monotonic() + 30
    while Path(f"/proc/{dropped.pid}").exists() and time.monotonic() < deadline:
        time.sleep(0.05)                               # the dropped command ends; telling its test fails quietly
    assert warm_command.run(["--version"], timeout=30).returncode == 0
    assert zygote.poll() is None and warm_command._zygote[0] is zygote       # the same zygote, not a new one
