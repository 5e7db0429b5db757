"""The project's FMUs in a strict C host (``tests/c_hosts/strict_host.c``) that makes every call FMI 2.0 allows or
forbids and checks each status (issue 29): the state machine, value references and types, what may be set when,
the communication points, the FMU state, resource URIs of every valid form and folders with awkward names, the
log's categories, and hundreds of normal exits.  What answers is the FMUs' guard layer, ``fmus/fmi2_guard.c``.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import urllib.parse
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import warm_command
from c_fmus.build import compiler
from conftest import SCENARIOS

from cosim.fmu_build import fmu_path
from cosim.interop import host_env
from cosim.master.fmi.archive import binary_member, read_description

HERE = Path(__file__).resolve().parent / "c_hosts"
MODELS = ("XYStage", "AdaptiveFuzzyController", "TrajectoryGenerator", "PidController")
pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler (cc or gcc): the host cannot be built")


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    import fmpy

    exe = tmp_path_factory.mktemp("strict_host") / "strict_host"
    subprocess.run([compiler(), "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-O1", "-Wall", "-Werror",
                    "-I", str(Path(fmpy.__file__).parent / "c-code"), str(HERE / "strict_host.c"), "-ldl",
                    "-o", str(exe)], check=True, capture_output=True, text=True)
    return exe


@pytest.fixture(scope="module")
def environment() -> dict[str, str]:
    """What `cosim host-env` prints for a C host, over this process's environment."""
    return {**os.environ, **host_env.host_environment().variables()}


class Unpacked:
    def __init__(self, model: str, fmu_dir: Path, into: Path) -> None:
        self.md = read_description(fmu_path(model, fmu_dir))
        self.folder = into / model
        with zipfile.ZipFile(fmu_path(model, fmu_dir)) as archive:
            archive.extractall(self.folder)
        self.binary = self.folder / binary_member(self.md)
        self.variables = {v.name: v for v in self.md.modelVariables}

    def first(self, **where) -> object | None:
        return next((v for v in self.md.modelVariables
                     if all(getattr(v, k) == value for k, value in where.items())), None)

    @property
    def uri(self) -> str:
        return (self.folder / "resources").as_uri()


def run(host: Path, fmu: Unpacked, lines: list[str], env: dict, tmp_path: Path) -> tuple[list[tuple], list[tuple]]:
    """The plan's answers, one (call, status, value) per line, and the logged (status, category, message)."""
    plan, out = tmp_path / "plan.txt", tmp_path / "out.txt"
    plan.write_text("".join(f"{line}\n" for line in lines))
    done = subprocess.run([str(host), str(fmu.binary), fmu.md.guid, str(plan), str(out)], capture_output=True,
                          text=True, env=env, timeout=120)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    answers, logs = [], []
    for line in out.read_text().splitlines():
        if line.startswith("log "):
            _, status, category, message = line.split(" ", 3)
            logs.append((int(status), category, message))
        else:
            _, call, status, *value = line.split(" ", 3)
            answers.append((call, status, value[0] if value else None))
    return answers, logs


@pytest.mark.parametrize("model", MODELS)
def test_every_call_gets_the_status_fmi_2_0_asks_for_and_a_refused_one_changes_nothing(host, fmu_dir, environment,
                                                                                      tmp_path, model):
    fmu = Unpacked(model, fmu_dir, tmp_path)
    output = fmu.first(causality="output", type="Real")
    # set before initialization ends only: a fixed parameter, else a start value (PidController's integral)
    fixed = fmu.first(causality="parameter", variability="fixed", type="Real") or fmu.first(
        causality="local", initial="exact", type="Real")
    tunable = fmu.first(causality="parameter", variability="tunable", type="Real")
    real_input = fmu.first(causality="input", type="Real")
    integer = fmu.first(type="Integer")
    start = float(fixed.start)
    plan: list[tuple[str, str]] = [                       # (call, expected status)
        (f"instantiate {fmu.uri}", "instance"),
        ("step 0 0.1", "error"),                          # not initialized
        (f"getreal {output.valueReference}", "error"),    # no get in the instantiated state
        (f"setreal {output.valueReference} 1", "error"),  # an output
        (f"setreal {fixed.valueReference} {start * 2 + 1}", "ok"),
        (f"setreal {fixed.valueReference} {start}", "ok"),
        ("exit", "error"),                                # not in initialization mode
        ("setup 0", "ok"),
        ("enter", "ok"),
        ("setup 0", "error"),                             # only before initialization
        (f"setreal {fixed.valueReference} {start}", "ok"),  # initial exact: settable in initialization mode
        (f"getreal {output.valueReference}", "ok"),
        ("exit", "ok"),
        (f"setreal {fixed.valueReference} {start * 2 + 1}", "error"),   # a fixed parameter after initialization
        (f"getreal {fixed.valueReference}", "ok"),        # as if the refused call had not been made
        (f"setreal {output.valueReference} 1", "error"),  # an output: it would overwrite the stage's state
        (f"getinteger {output.valueReference}", "error"),  # a Real asked for as an Integer
        ("getreal 999999", "error"),                      # no such value reference
        ("step 0 -0.1", "error"), ("step 0 0", "error"), ("step 0 nan", "error"),
        ("step 0.5 0.1", "error"),                        # not where the last step ended
        ("step 0 0.1", "ok"),
        ("getstate", "ok"),
        ("step 0.1 0.1", "ok"),
        ("setstate", "ok"),
        ("step 0.2 0.1", "error"),                        # the state restored: back at 0.1 s
        ("step 0.1 0.1", "ok"),
        ("serialize", "ok"),                              # serialized, read back and set: at 0.1 s again
        ("step 0.1 0.1", "ok"),
        ("freestate", "ok"),
        ("directional", "error"), ("cancel", "error"),
        ("enter", "error"),
        ("terminate", "ok"),
        ("step 0.2 0.1", "error"),
        (f"getreal {output.valueReference}", "ok"),       # terminated: values may be read
        ("reset", "ok"),
        (f"getreal {output.valueReference}", "error"),    # instantiated again
        ("setup 0", "ok"), ("enter", "ok"), ("exit", "ok"), ("step 0 0.1", "ok"),
        ("free", "ok"),
    ]
    if tunable is not None:
        plan[14:14] = [(f"setreal {tunable.valueReference} {float(tunable.start) * 1.1 + 0.1}", "ok")]
    if real_input is not None:
        plan[14:14] = [(f"setreal {real_input.valueReference} 0.25", "ok")]
    if integer is not None:
        plan[14:14] = [(f"getinteger {integer.valueReference}", "ok"),
                       (f"setinteger {integer.valueReference} {integer.start}", "error")]     # a fixed parameter
    answers, logs = run(host, fmu, [line for line, _ in plan], environment, tmp_path)
    assert [(line, status) for (line, _), (_, status, _) in zip(plan, answers)] == plan
    assert float(answers[[line for line, _ in plan].index(f"getreal {fixed.valueReference}")][2]) == start
    refused = sum(status == "error" for _, status in plan)
    errors = [entry for entry in logs if entry[0] == 3]
    assert len(errors) == refused and all(category == "logStatusError" for _, category, _ in errors)
    assert all(category not in ("NULL", "EMPTY") for _, category, _ in logs)
    assert any("not allowed in state instantiated" in m for _, _, m in errors)
    kind = "a fixed parameter" if fixed.causality == "parameter" else "a start value (initial exact)"
    assert any(f"{fixed.name} is {kind}, which is set before fmi2ExitInitializationMode only" in m
               for _, _, m in errors)
    assert any("does not follow on from the last one reached" in m for _, _, m in errors)


def resources_in(folder: Path, fmu: Unpacked) -> Path:
    target = folder / "resources"
    shutil.copytree(fmu.folder / "resources", target)
    return target


@pytest.mark.parametrize("name", ["with#hash", "pct%41", "é accent", "br[1]", "lit%20eral", "plain"])
def test_every_form_of_a_file_uri_finds_a_folder_of_any_name(host, fmu_dir, environment, tmp_path, name):
    fmu = Unpacked("PidController", fmu_dir, tmp_path)
    resources = resources_in(tmp_path / name, fmu)
    quoted = urllib.parse.quote(str(resources))
    forms = [resources.as_uri(), f"file:{quoted}", f"file://localhost{quoted}", f"FILE://LOCALHOST{quoted}",
             str(resources), f"{resources.as_uri()}/"]
    lines = [step for uri in forms for step in (f"instantiate {uri}", "setup 0", "enter", "exit", "step 0 0.1",
                                                 "free")]
    answers, logs = run(host, fmu, lines, environment, tmp_path)
    assert [a[1] for a in answers if a[0] == "instantiate"] == ["instance"] * len(forms), logs
    assert all(status == "ok" for call, status, _ in answers if call != "instantiate")
    assert not list(Path("/tmp").glob("cosim_fmu_*")) or name != "lit%20eral"    # a link made is removed at free


@pytest.mark.parametrize("uri, reason", [
    ("file:///no/such/folder", "the resource folder /no/such/folder (fmuResourceLocation file:///no/such/folder) is "
                               "not a folder this process can read: No such file or directory"),
    ("file://elsewhere/tmp", "names the host 'elsewhere': only this machine's files can be read"),
    ("file:///tmp/%zz", "'%' is not followed by two hex digits of a byte other than 0"),
    ("file:///tmp/%00", "'%' is not followed by two hex digits of a byte other than 0"),
    ("http://example.com/x", "is no file: URI of an absolute path"),
    ("", "no fmuResourceLocation given"),
])
def test_a_resource_location_that_cannot_be_read_is_null_with_the_reason(host, fmu_dir, environment, tmp_path, uri,
                                                                         reason):
    fmu = Unpacked("PidController", fmu_dir, tmp_path)
    answers, logs = run(host, fmu, [f"instantiate {uri}"], environment, tmp_path)
    assert answers == [("instantiate", "null", None)]
    assert [(status, category) for status, category, _ in logs] == [(3, "logStatusError")] and reason in logs[0][2]


@pytest.mark.slow
def test_hundreds_of_hosts_return_from_main_without_an_abort(host, fmu_dir, environment, tmp_path):
    """pythonfmu's runtime alone aborted 16 of 260 Compliance Checker runs at exit (its interpreter state freed
    twice: tests/test_pythonfmu_traps.py); each host here instantiates, steps and frees an FMU, and returns."""
    fmus = [Unpacked(model, fmu_dir, tmp_path) for model in MODELS]

    def one(k: int) -> tuple[int, str]:
        fmu = fmus[k % len(fmus)]
        folder = tmp_path / f"run{k}"
        folder.mkdir()
        plan, out = folder / "plan.txt", folder / "out.txt"
        plan.write_text(f"instantiate {fmu.uri}\nsetup 0\nenter\nexit\nstep 0 0.001\nterminate\nfree\n")
        done = subprocess.run([str(host), str(fmu.binary), fmu.md.guid, str(plan), str(out)], capture_output=True,
                              text=True, env=environment, timeout=120)
        return done.returncode, done.stderr + out.read_text()

    with ThreadPoolExecutor(max_workers=2) as pool:
        outcomes = list(pool.map(one, range(240)))
    failed = [(code, text[-300:]) for code, text in outcomes if code != 0 or "error" in text or "corrupted" in text]
    assert not failed, failed[:3]


@pytest.mark.slow
def test_cosim_runs_with_temporary_and_output_folders_of_awkward_names(fmu_dir, tmp_path):
    awkward = tmp_path / "tmp #1 %41 é [x]"
    awkward.mkdir()
    out = tmp_path / "out #2 %20 ü"
    done = warm_command.run(["run", str(SCENARIOS / "paper_circle.yaml"), "--duration", "0.02", "--no-figures",
                             "--fmu-dir", str(fmu_dir), "--out", str(out)],
                            env={**os.environ, "TMPDIR": str(awkward)}, timeout=120)
    assert done.returncode == 0, done.stderr
    assert (out / "run.json").is_file() and not list(awkward.iterdir())      # the scratch folders removed


GROWTH = """
import gc, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
md = read_model_description(fmu)
name = md.coSimulation.modelIdentifier
folder = extract(fmu)
def sample():
    gc.collect()
    classes = sum(1 for o in gc.get_objects() if isinstance(o, type) and o.__name__ == name)
    return len(sys.path), classes, int(open("/proc/self/statm").read().split()[1]) * 4096
rows = []
for n in range(60):
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=name, instanceName=f"i{n}")
    slave.instantiate(); slave.setupExperiment(startTime=0.0); slave.enterInitializationMode()
    slave.exitInitializationMode(); slave.doStep(0.0, 1e-3); slave.terminate(); slave.freeInstance()
    rows.append(sample())
print(rows[9][0], rows[-1][0], rows[-1][1] - rows[9][1], (rows[-1][2] - rows[9][2]) / 50)
"""


@pytest.mark.parametrize("model", MODELS)
def test_an_instantiation_leaves_no_sys_path_entry_and_pythonfmu_s_kept_class_only(fmu_dir, model):
    """60 instantiate/step/free cycles in one process: sys.path does not grow (pythonfmu's runtime adds an entry at
    every instantiation; the guard keeps one per folder while it is used); the runtime keeps the class each
    execution of the slave script made, one per cycle, and with it 15 to 35 kB (README, "What a host needs")."""
    import sys

    done = subprocess.run([sys.executable, "-c", GROWTH, str(fmu_path(model, fmu_dir))], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    first, last, classes, per_cycle = done.stdout.split()
    assert first == last and int(classes) == 50 and 0 < float(per_cycle) < 40_000
