"""No input turns the tool against its user: names, YAML aliases, tables that are no files, two cases with one name,
a full disk, an ``--out`` that is a link or a mount point, sizes without a bound, a malformed manifest, what a
killed run leaves, a raw NUL byte.  Each test is one way a hostile (or unlucky) user broke an earlier version."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import warm_command
from conftest import REPO, SCENARIOS

from cosim.errors import CosimError, ScenarioError, listed
from cosim.input_limits import InputLimits, excerpt, using
from cosim.processes.executor import CaseEvent
from cosim.processes.owned_scratch import owned_folder, release, remove_dead
from cosim.runs.run_result import RunResult
from cosim.scenario.reader import describe
from cosim.scenario.scenario_loader import load_scenario
from cosim.studies.progress_bars import StudyEstimate

PAPER = SCENARIOS / "paper_circle.yaml"
GiB = 1 << 30


def one_line_error(done: subprocess.CompletedProcess, code: int = 2) -> str:
    """The command's one line on stderr (no traceback), having ended with ``code``."""
    assert done.returncode == code, (done.returncode, done.stdout, done.stderr)
    assert "Traceback" not in done.stderr, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    return lines[0]


def scenario_text(name: str | None = None, extra: str = "") -> str:
    text = PAPER.read_text().replace("duration: 10.0", "duration: 0.02")
    if name is not None:
        text = text.replace("name: paper_circle", f"name: {json.dumps(name)}")
    assert "name: paper_circle" not in text or name is None
    return text + extra


# -- 1. a name is a name ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name, problem", [
    ("../..", "name: holds '/': a name is no path"), ("/tmp/elsewhere", "name: holds '/': a name is no path"),
    ("..", "name: starts with a dot"), ("a\x00b", "name: holds the control character '\\x00'"),
    ("tab\there", "name: holds the control character '\\t'"), ("back\\slash", "name: holds '\\\\'"),
    ("é" * 113, "name: is 226 bytes long (UTF-8); at most 224"),
    ("  ", "name: begins or ends with a space"), ("a\u2028b", "name: holds the control character '\\u2028'"),
])
def test_a_name_is_refused_at_its_line_when_it_could_name_a_folder_elsewhere(tmp_path, name, problem):
    (tmp_path / "s.yaml").write_text(scenario_text(name), encoding="utf-8")
    done = warm_command.cosim("run", "s.yaml", tmpdir=tmp_path, cwd=tmp_path)
    line = one_line_error(done)
    at = next(k for k, text in enumerate(scenario_text(name).splitlines(), 1) if text.startswith("name:"))
    assert line.startswith(f"error: s.yaml: line {at}, column 1: ") and problem in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]        # nothing made, results/ neither


def test_a_file_whose_name_makes_a_bad_default_name_says_so(tmp_path):
    (tmp_path / ".hidden.yaml").write_text(scenario_text().replace("name: paper_circle\n", ""))
    line = one_line_error(warm_command.cosim("check", ".hidden.yaml", tmpdir=tmp_path, cwd=tmp_path))
    assert "the file's name gives the scenario the name '.hidden', which starts with a dot; give it a name" in line


def test_a_sweep_case_whose_folder_name_would_be_too_long_is_refused_before_anything_runs(tmp_path):
    value = "x" * 300
    (tmp_path / "s.yaml").write_text(scenario_text(extra=f"sweep: {{description: [{value}]}}\n"))
    line = one_line_error(warm_command.cosim("run", "s.yaml", "--out", "out", tmpdir=tmp_path, cwd=tmp_path))
    assert "sweep: the case 'paper_circle[description=xxx" in line and "a case's folder may have at most 235" in line
    assert not (tmp_path / "out").exists()


# -- 2. YAML aliases ----------------------------------------------------------------------------------------
def laughs(mapping: bool) -> str:
    """A billion laughs: nine levels of nine aliases each (a list of lists, or mappings of mappings)."""
    lines = ["name: laughs", "duration: 1", "step: 0.1"]
    lines.append('a: &a {x: lol, y: lol}' if mapping else 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol"]')
    previous = "a"
    for level in "bcdefghi":
        items = ", ".join((f"k{k}: *{previous}" if mapping else f"*{previous}") for k in range(9))
        lines.append(f"{level}: &{level} " + (f"{{{items}}}" if mapping else f"[{items}]"))
        previous = level
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("mapping", [False, True])
def test_aliases_that_expand_a_small_file_a_billion_times_are_refused_at_their_line(tmp_path, mapping):
    (tmp_path / "laughs.yaml").write_text(laughs(mapping))
    started = time.monotonic()
    done = warm_command.cosim("check", "laughs.yaml", tmpdir=tmp_path, cwd=tmp_path,
                              limits={"RLIMIT_AS": 3 * GiB})
    line = one_line_error(done)
    assert time.monotonic() - started < 20
    assert "laughs.yaml: line 10, column 4: the document has more than 2,000,000 nodes, its aliases followed " \
           "(yaml_nodes; --limit yaml_nodes=N raises it)" in line, line


@pytest.mark.parametrize("text, message", [
    ("duration: 1\nx: &a [*a]\n", "line 2, column 4: an alias stands inside the node it names: the document would "
                                   "contain itself"),
    ("duration: 1\nx: &a {k: [1, *a]}\n", "line 2, column 11: an alias stands inside the node it names"),
    ("duration: 1\nx: " + "{a: " * 250 + "1" + "}" * 250 + "\n", "line 2, column 400: the document nests mappings "
                                                                 "and lists more than 100 levels deep"),
])
def test_a_document_that_contains_itself_or_nests_too_deep_is_refused_at_its_line(tmp_path, text, message):
    (tmp_path / "s.yaml").write_text(text)
    started = time.monotonic()
    line = one_line_error(warm_command.cosim("check", "s.yaml", tmpdir=tmp_path, cwd=tmp_path,
                                             limits={"RLIMIT_AS": 3 * GiB}))
    assert time.monotonic() - started < 20 and f"error: s.yaml: {message}" in line, line


def test_a_value_that_aliases_make_huge_is_quoted_as_fast_as_a_short_one():
    value = ["lol"] * 9
    for _ in range(8):
        value = [value] * 9                            # 387,420,489 strings, were it printed whole
    started = time.perf_counter()
    text = describe(value)
    assert time.perf_counter() - started < 0.1 and len(text) <= 70 and text.startswith("a list [[[[")


def test_the_node_limit_is_the_tools_not_the_files(tmp_path):
    """A scenario cannot raise the limit it is read under: only the command line (or a program) can."""
    (tmp_path / "s.yaml").write_text(scenario_text() + "limits: {internal_steps: 1.0e+7}\n")
    with using(InputLimits(yaml_nodes=10)):
        with pytest.raises(Exception, match="more than 10 nodes"):
            load_scenario(tmp_path / "s.yaml")
    assert load_scenario(tmp_path / "s.yaml").name == "paper_circle"
    assert InputLimits().with_values({"yaml_nodes": "1e7"}).yaml_nodes == 10_000_000
    for bad in ("inf", "1e400", "nan", "0"):
        with pytest.raises(CosimError, match=f"--limit yaml_nodes={bad}: expected a whole number >= 1"):
            InputLimits().with_values({"yaml_nodes": bad})
    (tmp_path / "raised.yaml").write_text(scenario_text() + "limits: {yaml_nodes: 1.0e+9}\n")
    with pytest.raises(ScenarioError, match="limits.yaml_nodes: unknown key"):
        load_scenario(tmp_path / "raised.yaml")


# -- 3. tables that are not regular files ----------------------------------------------------------------------
def table_scenario(tmp_path: Path, table: str) -> Path:
    text = (SCENARIOS / "csv_trajectory.yaml").read_text().replace("file: data/square_path.csv", f"file: {table}")
    assert f"file: {table}" in text
    (tmp_path / "t.yaml").write_text(text.replace("duration: 8.0", "duration: 0.02"))
    return tmp_path / "t.yaml"


def test_a_fifo_as_a_table_is_refused_at_once_not_waited_on(tmp_path):
    os.mkfifo(tmp_path / "fifo.csv")
    table_scenario(tmp_path, str(tmp_path / "fifo.csv"))
    started = time.monotonic()
    line = one_line_error(warm_command.run(["check", "t.yaml"], cwd=tmp_path, timeout=30))
    assert time.monotonic() - started < 15
    assert f"references.x.file: CSV file {tmp_path / 'fifo.csv'} is a FIFO (named pipe), not a regular file" in line


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/null"])
def test_a_device_is_neither_a_scenario_nor_a_table(tmp_path, device):
    line = one_line_error(warm_command.run(["check", device], cwd=tmp_path, timeout=30, limits={"RLIMIT_AS": 3 * GiB}))
    assert line == f"error: {device}: the file is a character device, not a regular file"
    table_scenario(tmp_path, device)
    line = one_line_error(warm_command.run(["check", "t.yaml"], cwd=tmp_path, timeout=30))
    assert f"CSV file {device} is a character device, not a regular file" in line


def test_a_table_larger_than_its_limit_is_refused_and_the_limit_raised_on_the_command_line(tmp_path):
    rows = "".join(f"{k * 0.5},{k},{-k}\n" for k in range(20))
    (tmp_path / "square.csv").write_text("time,x,y\n" + rows)
    table_scenario(tmp_path, str(tmp_path / "square.csv"))
    line = one_line_error(warm_command.run(["check", "t.yaml", "--limit", "table_bytes=100"], cwd=tmp_path,
                                           timeout=60))
    assert "bytes; at most 100 are read (table_bytes; --limit table_bytes=N raises it)" in line
    assert warm_command.run(["check", "t.yaml"], cwd=tmp_path, timeout=60).returncode == 0


def test_an_error_about_a_table_quotes_it_by_a_short_excerpt_only(tmp_path):
    """/proc/self/environ as a table: a header made of the whole environment; the message quotes 80 characters."""
    table_scenario(tmp_path, "/proc/self/environ")
    env = {**os.environ, "COSIM_TEST_SECRET": "s3cr3t-" + "z" * 200}
    done = warm_command.run(["check", "t.yaml"], env=env, cwd=tmp_path, timeout=60)
    line = one_line_error(done)
    assert "has no column 'time' (columns: " in line and len(line) < 400
    assert "s3cr3t" not in done.stderr
    assert excerpt("a\x00b" + "c" * 100) == "a\\x00b" + "c" * 74 + "..."


# -- 4. two cases with one name ------------------------------------------------------------------------------
def test_a_case_named_as_a_file_of_its_study_is_refused_before_any_runs(tmp_path):
    (tmp_path / "a.yaml").write_text(scenario_text("sweep.csv"))
    (tmp_path / "b.yaml").write_text(scenario_text("b"))
    line = one_line_error(warm_command.cosim("run", "a.yaml", "b.yaml", "--out", "study", tmpdir=tmp_path,
                                             cwd=tmp_path))
    assert "a case of the study is named 'sweep.csv'" in line and "as a file the study writes beside" in line
    assert not (tmp_path / "study").exists()


@pytest.mark.slow
def test_a_large_study_says_so_before_its_cases_run(tmp_path, monkeypatch, capsys):
    """StudyEstimate is wired into a study's run: with the threshold lowered, a study of two cases says how many."""
    from cosim.processes.stop_signals import StopSignals
    from cosim.runs.run_options import RunOptions
    from cosim.studies import progress_bars
    from cosim.studies.study_runner import StudyOptions, run_scenarios

    monkeypatch.setattr(progress_bars, "LARGE_STUDY", 1)
    (tmp_path / "s.yaml").write_text(scenario_text(extra="sweep: {duration: [0.01, 0.02]}\n"))
    with StopSignals() as stops:
        code = run_scenarios([str(tmp_path / "s.yaml")], RunOptions(no_figures=True), StudyOptions(workers=1),
                             str(tmp_path / "out"), stops)
    assert code == 0
    assert "a study of 2 cases on " in capsys.readouterr().err


def test_two_cases_with_one_name_are_refused_naming_both_before_any_runs(tmp_path):
    (tmp_path / "other.yaml").write_text(PAPER.read_text())
    for files in (["p.yaml", "p.yaml"], ["p.yaml", "other.yaml"]):
        shutil.copy(PAPER, tmp_path / "p.yaml")
        line = one_line_error(warm_command.cosim("run", *files, "--out", "out", tmpdir=tmp_path, cwd=tmp_path))
        assert line == (f"error: two cases of the study are both named 'paper_circle', so they would share a folder: "
                        f"{files[0]} and {files[1]}; give each its own name (name:), or give a file once")
        assert not (tmp_path / "out").exists()


# -- 5 and 6. a full disk, an --out that is a link or a mount point ----------------------------------------------
def _namespace_works() -> bool:
    """Whether this process may make a mount namespace of its own with a tmpfs in it (root, or user namespaces)."""
    unshare = shutil.which("unshare")
    if unshare is None:
        return False
    done = subprocess.run([unshare, "-rm", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"], capture_output=True)
    return done.returncode == 0


needs_a_mount = pytest.mark.skipif(not _namespace_works(), reason="no mount namespace of our own (unshare -rm, "
                                                                   "mount -t tmpfs) on this machine")


def in_small_disk(tmp_path: Path, script: str, size: str = "330k") -> subprocess.CompletedProcess:
    """``script`` (sh) in a mount namespace of its own, with a tmpfs of ``size`` at ``tmp_path/small``."""
    (tmp_path / "small").mkdir(exist_ok=True)
    return subprocess.run(["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o size={size} tmpfs {tmp_path / 'small'} "
                           f"&& {script}"], capture_output=True, text=True, timeout=300, cwd=REPO)


@needs_a_mount
@pytest.mark.slow
def test_a_full_disk_is_one_line_and_leaves_the_earlier_run_as_it_was(tmp_path):
    out = tmp_path / "small" / "out"
    cosim = f"{sys.executable} -m cosim run {PAPER} --no-figures --out {out}"
    done = in_small_disk(tmp_path, f"{cosim} --duration 0.05 > /dev/null && md5sum {out}/* > {tmp_path}/before && "
                                   f"{cosim} --duration 0.6; echo exit=$?; md5sum {out}/* > {tmp_path}/after; "
                                   f"ls -A {tmp_path / 'small'}")
    assert "exit=3" in done.stdout, done.stdout + done.stderr
    errors = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(errors) == 1 and errors[0].startswith("error: ") and "No space left on device" in errors[0], errors
    assert "nothing was written, the earlier run there is as it was" in errors[0]
    assert (tmp_path / "before").read_text() == (tmp_path / "after").read_text()       # byte for byte
    assert done.stdout.split("exit=3")[1].split() == [".out.lock", "out"]                # nothing beside it


@needs_a_mount
@pytest.mark.slow
def test_a_disk_that_fills_while_the_run_grows_keeps_the_earlier_run(tmp_path):
    """An error-controlled run records more rows than it reserved at its start: the disk fills while it runs, and
    the earlier run in the folder stays as it was, not replaced by a partial one."""
    out = tmp_path / "small" / "out"
    first = f"{sys.executable} -m cosim run {PAPER} --no-figures --out {out} --duration 0.05"
    grown = f"{sys.executable} -m cosim run {SCENARIOS / 'circle_error_controlled.yaml'} --step 0.5 --no-figures " \
            f"--out {out}"
    done = in_small_disk(tmp_path, f"{first} > /dev/null && md5sum {out}/* > {tmp_path}/before && {grown} > /dev/null;"
                                   f" echo exit=$?; md5sum {out}/* > {tmp_path}/after; ls -A {tmp_path / 'small'}",
                         size="400k")
    assert "exit=3" in done.stdout, done.stdout + done.stderr
    errors = [line for line in done.stderr.splitlines() if line.strip()]
    assert errors == [f"error: cannot reserve 0.4 MiB for the results in {out}: No space left on device; nothing was "
                      f"written, the earlier run there is as it was"], errors
    assert (tmp_path / "before").read_text() == (tmp_path / "after").read_text()
    assert done.stdout.split("exit=3")[1].split() == [".out.lock", "out"]


@needs_a_mount
def test_an_out_that_is_a_bind_mount_of_the_same_file_system_is_refused_before_the_run(tmp_path):
    bound = tmp_path / "small" / "bound"
    done = in_small_disk(tmp_path, f"mkdir {tmp_path}/small/source {bound} && mount --bind {tmp_path}/small/source "
                                   f"{bound} && {sys.executable} -m cosim run {PAPER} --duration 0.02 --out {bound}; "
                                   f"echo exit=$?")
    assert "exit=2" in done.stdout, done.stdout + done.stderr
    assert f"error: --out {bound}: is a mount point" in done.stderr


def test_an_out_that_loops_or_is_too_long_is_one_line(tmp_path):
    (tmp_path / "loop").symlink_to("loop")
    for out, message in (("loop", "a symbolic link that leads back to itself"), ("x" * 300, "File name too long")):
        line = one_line_error(warm_command.cosim("run", str(PAPER), "--out", out, tmpdir=tmp_path, cwd=tmp_path))
        assert line.startswith("error: --out ") and line.endswith(message), line


def test_a_killed_runs_work_folder_is_pruned_to_the_cases_it_finished_when_the_next_run_starts(tmp_path):
    """The next run into the folder keeps of a dead run's work folder what a study takes from it (its cases with a
    run.json, without their reserved block files) and removes the rest at once: it holds disk and nothing else."""
    from cosim.runs.run_folder import RunFolder

    dead = tmp_path / ".out.new-abcd1234"
    (dead / "done").mkdir(parents=True)
    (dead / "done" / "run.json").write_text("{}")
    (dead / "done" / ".timeseries.block").write_bytes(b"\0" * 4096)
    (dead / "running").mkdir()
    (dead / "running" / ".timeseries.block").write_bytes(b"\0" * 4096)
    (dead / "timeseries.csv").write_text("time\n")                      # a single run's files
    single = tmp_path / ".out.new-efgh5678"
    single.mkdir()
    (single / ".timeseries.block").write_bytes(b"\0" * 4096)
    other = tmp_path / ".out.new-x.new-ijkl9012"                        # a run into "out.new-x": not this one's
    other.mkdir()
    with RunFolder(tmp_path / "out") as folder:
        assert folder.leftovers == [dead] and not single.exists() and other.is_dir()
        assert sorted(p.name for p in dead.rglob("*")) == ["done", "run.json"]


def test_no_cleaner_sees_an_owned_folder_before_its_owner_has_locked_it(tmp_path):
    """Two processes make and release owned folders while a third removes the dead owners' folders, for 1.5 s: no
    owner loses its folder or fails to lock it."""
    script = (f"import sys, time; sys.path.insert(0, {str(REPO)!r}); from cosim.processes.owned_scratch import *\n"
              f"end, made = time.monotonic() + 1.5, 0\n"
              f"while time.monotonic() < end:\n"
              f"    if sys.argv[1] == 'clean':\n        remove_dead('cosim_race_', {str(tmp_path)!r}); continue\n"
              f"    folder = owned_folder('cosim_race_', {str(tmp_path)!r}); (folder / 'x').write_text('1')\n"
              f"    assert (folder / 'x').read_text() == '1'; release(folder); made += 1\n"
              f"print(made)\n")
    processes = [subprocess.Popen([sys.executable, "-c", script, role], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True) for role in ("make", "make", "clean")]
    outcomes = [p.communicate(timeout=60) for p in processes]
    assert all(p.returncode == 0 for p in processes), [err for _, err in outcomes]
    assert all(int(out) > 100 for out, _ in outcomes[:2])


def test_an_out_that_is_a_link_writes_into_its_target_and_keeps_the_link(tmp_path):
    (tmp_path / "target").mkdir()
    (tmp_path / "link").symlink_to("target")
    for _ in range(2):                                   # a new folder, then a run replacing the earlier one
        done = warm_command.cosim("run", str(PAPER), "--duration", "0.02", "--no-figures", "--out", "link",
                                  tmpdir=tmp_path, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        assert (tmp_path / "link").is_symlink() and os.readlink(tmp_path / "link") == "target"
        assert json.loads((tmp_path / "target" / "run.json").read_text())["status"] == "complete"
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith("cosim")) == [
        ".target.lock", "link", "target"]


@needs_a_mount
def test_an_out_that_is_a_mount_point_is_refused_before_the_run(tmp_path):
    mount = tmp_path / "small"
    done = in_small_disk(tmp_path, f"touch {mount}/mine && {sys.executable} -m cosim run {PAPER} --duration 0.02 "
                                   f"--out {mount}; echo exit=$?; ls -A {mount}; ls -A {tmp_path}")
    assert "exit=2" in done.stdout, done.stdout + done.stderr
    assert done.stderr.strip() == (f"error: --out {mount}: is a mount point; a run's folder is replaced as a whole, "
                                   f"which a mount point cannot be: give a folder inside it (--out {mount / 'run'})")
    after = done.stdout.split("exit=2")[1].split()
    assert after == ["mine", "small"]                    # the mount untouched, nothing beside it


# -- 7. sizes ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("more", [[], ["--dask", "local"]])
def test_workers_past_their_bound_are_refused_saying_how_to_raise_it(tmp_path, more):
    cores = len(os.sched_getaffinity(0))
    line = one_line_error(warm_command.cosim("run", str(SCENARIOS / "sweep_gains.yaml"), "--workers", "1000", *more,
                                             tmpdir=tmp_path, cwd=tmp_path))
    assert line == (f"error: --workers 1000: at most {4 * cores} processes run at once (4 per core this process may "
                    f"use, {cores} here; workers_per_core; --limit workers_per_core=N raises it)")
    assert not (tmp_path / "results").exists()


def test_a_large_study_says_how_many_cases_and_then_how_long_it_will_take():
    class Stream:
        def __init__(self):
            self.lines = []

        def write(self, text):
            self.lines += [line for line in text.splitlines() if line]

        def flush(self):
            pass

    stream = Stream()
    estimate = StudyEstimate(1000, 2, "2 local worker processes", True, stream)
    assert stream.lines == ["a study of 1000 cases on 2 local worker processes; the time it takes follows once its "
                            "first 2 have ended"]
    scenario = load_scenario(PAPER)
    taken = RunResult(scenario, "complete", reused=True)
    estimate.report(CaseEvent("finished", "old", outcome=taken))        # taken from an earlier run: no time
    estimate.started -= 10.0                                            # the first round took 10 s
    for key in ("a", "b"):
        estimate.report(CaseEvent("finished", key, outcome=RunResult(scenario, "complete")))
    assert stream.lines[1] == "2 of 999 cases ended in 10 s: about 83 min left"
    for key in ("c", "d"):
        estimate.report(CaseEvent("finished", key, outcome=RunResult(scenario, "complete")))
    assert len(stream.lines) == 2                                        # said once
    small = StudyEstimate(100, 2, "here", True, stream)
    small.report(CaseEvent("finished", "a", outcome=RunResult(scenario, "complete")))
    assert len(stream.lines) == 2                                        # 100 cases or fewer say nothing
    assert listed([f"case{k}" for k in range(12)]) == ("case0, case1, case2, case3, case4, case5, case6, case7, "
                                                       "case8, case9 and 2 more")
    assert listed(["a", "b"]) == "a, b"


# -- 8. a malformed manifest -----------------------------------------------------------------------------------
def test_a_malformed_manifest_gives_one_line_per_problem_and_an_edited_text_is_said(tmp_path):
    done = warm_command.cosim("run", str(PAPER), "--duration", "0.02", "--no-figures", "--out", "run",
                              tmpdir=tmp_path, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    record = json.loads((tmp_path / "run" / "run.json").read_text())
    edited = json.loads(json.dumps(record))
    edited["manifest"]["scenario"]["text"] = edited["manifest"]["scenario"]["text"].replace("# ", "#  ", 1)
    (tmp_path / "run" / "run.json").write_text(json.dumps(edited))
    done = warm_command.cosim("rerun", "run", tmpdir=tmp_path, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "the scenario text in run/run.json is not the one the run recorded (sha256 recorded" in done.stderr
    assert "rerunning the text as it is now" in done.stderr
    broken = json.loads(json.dumps(record))
    broken["manifest"]["scenario"]["file"] = 3
    broken["manifest"]["fmus"] = "s"
    broken["manifest"]["options"] = None
    (tmp_path / "run" / "run.json").write_text(json.dumps(broken))
    done = warm_command.cosim("rerun", "run", tmpdir=tmp_path, cwd=tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.splitlines() == [
        "error: run/run.json: the manifest cannot be rerun:",
        "  manifest.scenario.file: expected a path (text), found a number 3",
        "  manifest.options: expected an object, found null",
        "  manifest.fmus: expected a list of objects, each with an instance, a path and a sha256, found a text \"s\""]
    broken["manifest"] = {**record["manifest"], "options": {**record["manifest"]["options"], "step": "fast"}}
    (tmp_path / "run" / "run.json").write_text(json.dumps(broken))
    done = warm_command.cosim("rerun", "run", tmpdir=tmp_path, cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.splitlines() == [
        "error: run/run.json: the manifest cannot be rerun:",
        "  manifest.options.step: expected a finite number or null, found 'fast'"]
    broken["manifest"] = {**record["manifest"], "scenario": ["a", "list"]}
    (tmp_path / "run" / "run.json").write_text(json.dumps(broken))
    done = warm_command.cosim("rerun", "run", tmpdir=tmp_path, cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.splitlines() == [
        "error: run/run.json: the manifest cannot be rerun:",
        "  manifest.scenario: expected an object with the scenario's text, found list"]


# -- 9. what a killed run leaves ------------------------------------------------------------------------------
def test_a_folder_of_a_dead_owner_is_removed_by_the_next_one_and_a_live_ones_is_not(tmp_path):
    child = subprocess.run([sys.executable, "-c", "import os, sys; from cosim.processes.owned_scratch import "
                            f"owned_folder; print(owned_folder('cosim_worker_', {str(tmp_path)!r})); sys.stdout.flush(); "
                            "os.kill(os.getpid(), 9)"], capture_output=True, text=True)
    dead = Path(child.stdout.strip())
    assert child.returncode == -signal.SIGKILL and dead.is_dir() and f"cosim_worker_{dead.name.split('_')[2]}" in dead.name
    mine = owned_folder("cosim_worker_", tmp_path)          # removes the dead one first
    assert not dead.exists() and mine.is_dir()
    assert remove_dead("cosim_worker_", tmp_path) == []      # this process is alive: its folder stays
    release(mine)
    assert not mine.exists()


FAULTY_LONG = ("name: long\nduration: {duration}\nstep: 0.01\nsystem:\n  instances:\n"
               "    - {{name: faulty_x, fmu: {fmu}, parameters: {{fault: none}}}}\nrecord: [faulty_x.x]\n")


@pytest.mark.slow
def test_a_killed_supervisors_scratch_is_removed_by_the_next_run(tmp_path, faulty_fmu):
    (tmp_path / "long.yaml").write_text(FAULTY_LONG.format(duration=20000, fmu=faulty_fmu))
    command = warm_command.start(["run", str(tmp_path / "long.yaml"), "--no-figures", "--out", str(tmp_path / "out")],
                                 tmpdir=tmp_path)
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob("cosim_worker_*/cosim_*")) and time.monotonic() < deadline:
        time.sleep(0.05)                                  # the worker has extracted its FMU
    assert list(tmp_path.glob("cosim_worker_*")), "the run did not start"
    command.kill()                                        # SIGKILL: no clean-up of its own
    command.communicate(30)
    time.sleep(0.5)                                       # its worker dies with it (PR_SET_PDEATHSIG)
    left = list(tmp_path.glob("cosim_worker_*"))
    assert left                                           # what SIGKILL leaves ...
    (tmp_path / "short.yaml").write_text(FAULTY_LONG.format(duration=0.05, fmu=faulty_fmu))
    done = warm_command.cosim("run", "short.yaml", "--no-figures", "--out", "short", tmpdir=tmp_path, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert not list(tmp_path.glob("cosim_worker_*"))      # ... the next run removes


@pytest.mark.slow
def test_a_study_killed_by_sigkill_loses_no_finished_case(tmp_path, faulty_fmu):
    """Two short cases end, the third runs when the command is killed; the next run into the same folder takes the
    two from the dead run's work folder instead of computing them again, and removes what the dead one left."""
    (tmp_path / "sweep.yaml").write_text(FAULTY_LONG.format(duration=0.05, fmu=faulty_fmu)
                                         + "sweep: {duration: [0.05, 0.06, 20000]}\n")
    command = subprocess.Popen([sys.executable, "-m", "cosim", "run", "sweep.yaml", "--workers", "1", "--no-figures",
                                "--out", "out"], cwd=tmp_path, env={**os.environ, "TMPDIR": str(tmp_path)},
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        done = [p for p in tmp_path.glob(".out.new-*/*/run.json")]
        if len(done) == 2:
            break
        time.sleep(0.05)
    assert len(done) == 2, "the two short cases did not end"
    time.sleep(0.3)
    os.killpg(command.pid, signal.SIGKILL)               # the command and its case processes, at once
    command.communicate(timeout=30)
    time.sleep(0.5)
    # what it left: its work folder, and its forkserver's folder (in /tmp where TMPDIR is too deep for a socket)
    pool = [p for folder in (tmp_path, Path("/tmp")) for p in folder.glob(f"cosim_pool_{command.pid}_*")]
    assert list(tmp_path.glob(".out.new-*")) and pool
    again = subprocess.run([sys.executable, "-m", "cosim", "run", "sweep.yaml", "--workers", "1", "--no-figures",
                            "--out", "out"], cwd=tmp_path, env={**os.environ, "TMPDIR": str(tmp_path)},
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    taken = [line for line in again.stdout.splitlines() if "taken, not run" in line]
    assert len(taken) == 2 and "long[duration=0.05]" in taken[0] and "long[duration=0.06]" in taken[1]
    assert not list(tmp_path.glob(".out.new-*")) and not any(p.exists() for p in pool)
    assert not list(tmp_path.glob("pymp-*")) and not list(tmp_path.glob("cosim_worker_*"))


# -- 10. a raw NUL byte ------------------------------------------------------------------------------------------
def test_a_raw_nul_byte_is_one_line_with_its_line_and_column(tmp_path):
    (tmp_path / "nul.yaml").write_bytes(b"name: a\x00b\nduration: 1\n")
    line = one_line_error(warm_command.run(["check", "nul.yaml"], cwd=tmp_path, timeout=30))
    assert line == ("error: nul.yaml: line 1, column 8: invalid YAML: character \\x00 (#x0000): control characters "
                    "are not allowed")
