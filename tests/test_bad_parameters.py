"""A bad parameter (stage x.J = -1) in every host: the FMU fails fmi2ExitInitializationMode with fmi2Error.

pythonfmu 0.7.0 fails it only on an exception (``support.check_setup`` raises), as fmi2Fatal; the FMU's guard
layer (``fmus/fmi2_guard.c``) reports fmi2Error (the other instances go on) and passes the reason on whatever
the host's debug logging.  What each host then does is pinned here, each in a subprocess (a host may abort):
- FMPy ``simulate_fmu`` raises; the reason is in the FMU's log, with debug logging on or off;
- our master (``cosim run``) exits 2 with the FMU's reason, and frees the instance without terminating it;
- libcosim prints the reason and aborts the process (its thread pool lets the error escape; a C FMU
  that returns fmi2Error does the same);
- Ecos ignores the status and runs on, reporting nothing (it turns FMU logging off);
- a host that terminates and frees the instance after the failure (Ecos, a C host): the termination is refused
  (FMI 2.0 allows only freeing and resetting then), the free is safe.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import warm_command
from conftest import REFERENCE_FMUS, SCENARIOS

from cosim.interop.export import standalone_system, write_osp, write_ssp
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides

REASON = "invalid parameter: J must be a finite number > 0, got -1.0"


def _python(script: str, *args: str, timeout: float = 300, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(script), *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


@pytest.fixture(scope="module")
def bad_scenario(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("bad") / "bad_j.yaml"
    path.write_text((SCENARIOS / "paper_circle.yaml").read_text() + "parameters:\n  stage: {x.J: -1}\n")
    return path


@pytest.fixture(scope="module")
def bad_exported(bad_scenario, fmu_dir, tmp_path_factory):
    scenario = with_overrides(load_scenario(bad_scenario), duration=0.1, coupling="jacobi")
    system = standalone_system(scenario, fmu_dir)
    out = tmp_path_factory.mktemp("bad_export")
    return write_ssp(system, scenario, out / "bad.ssp"), write_osp(system, scenario, out / "osp").parent


FMPY = """
    import sys
    from fmpy import simulate_fmu
    from fmpy.fmi1 import FMICallException
    logged = []
    def logger(environment, name, status, category, message):
        logged.append((status, message.decode()))
    try:
        simulate_fmu(sys.argv[1], stop_time=0.1, step_size=0.01, start_values={"x.J": -1.0},
                     debug_logging=sys.argv[2] == "on", logger=logger)
    except FMICallException as exc:
        print("raised:", exc)
    print(logged)
"""


def test_fmpy_simulate_fmu_raises_and_the_fmus_log_has_the_reason(stage_fmu):
    done = _python(FMPY, str(stage_fmu), "on")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0] == "raised: fmi2ExitInitializationMode failed with status 3 (error)."
    reason = (3, "Fatal py exception encountered: [exitInitializationMode] PyObject_CallMethod\n"
                 f"XYStage: {REASON}")
    assert eval(lines[1])[0] == reason and eval(lines[1])[1][0] == 1           # the guard's warning follows
    quiet = _python(FMPY, str(stage_fmu), "off")      # pythonfmu logs its errors only with debug logging: not so here
    assert quiet.stdout.splitlines()[0] == lines[0] and eval(quiet.stdout.splitlines()[1])[0] == reason


@pytest.mark.slow
def test_cosim_run_exits_2_with_the_fmus_reason(bad_scenario, fmu_dir, tmp_path):
    done = warm_command.run(["run", str(bad_scenario), "--duration", "0.1",
                             "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "out")], timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr == (f"error: {bad_scenario}: instance 'stage' reported errors during initialization:\n"
                           f"  stage: {REASON}\n")
    assert not (tmp_path / "out").exists()


LIBCOSIM = """
    import sys
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_osp_config_file(osp_path=sys.argv[1])
    print("simulate_until:", execution.simulate_until(target_time=100_000_000), flush=True)
"""


@pytest.mark.slow
def test_libcosim_prints_the_reason_and_aborts(bad_exported, tmp_path):
    pytest.importorskip("libcosimpy", reason="make test installs libcosimpy (the 'tools' extra)")
    _, osp = bad_exported
    done = _python(LIBCOSIM, str(osp), env={**os.environ, "TMPDIR": str(tmp_path)})
    assert done.returncode == -6, (done.returncode, done.stdout, done.stderr[-2000:])     # SIGABRT
    assert "terminate called after throwing an instance of 'cosim::error'" in done.stderr
    assert f"stage: {REASON}" in done.stdout + done.stderr
    assert "simulate_until" not in done.stdout


DAHLQUIST = REFERENCE_FMUS / "Dahlquist.fmu"


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc to build the C FMU")
@pytest.mark.skipif(not DAHLQUIST.is_file(), reason=f"needs the Reference FMUs ({DAHLQUIST})")
def test_libcosim_aborts_on_any_fmu_that_fails_initialization(tmp_path):
    """The Reference FMU Dahlquist, rebuilt from its sources to return fmi2Error (not fatal) at
    fmi2ExitInitializationMode for k < 0: libcosim aborts the same way, so it is libcosim, not pythonfmu."""
    pytest.importorskip("libcosimpy", reason="make test installs libcosimpy (the 'tools' extra)")
    import zipfile

    import fmpy

    src = tmp_path / "fmu"
    with zipfile.ZipFile(DAHLQUIST) as z:
        z.extractall(src)
    cosim_c = src / "sources" / "cosimulation.c"
    cosim_c.write_text(cosim_c.read_text().replace(
        "Status configurate(ModelInstance* comp) {\n",
        'Status configurate(ModelInstance* comp) {\n    if (M(k) < 0) { logError(comp, "k must be >= 0"); return Error; }\n',
        1))
    subprocess.run(["gcc", "-shared", "-fPIC", "-DDISABLE_PREFIX", "-I", str(src / "sources"),
                    "-I", str(Path(fmpy.__file__).parent / "c-code"), str(src / "sources" / "all.c"),
                    "-o", str(src / "binaries" / "linux64" / "Dahlquist.so")], check=True, timeout=120)
    osp = tmp_path / "osp"
    osp.mkdir()
    with zipfile.ZipFile(osp / "Dahlquist.fmu", "w") as z:
        for path in (src / "modelDescription.xml", src / "binaries" / "linux64" / "Dahlquist.so"):
            z.write(path, path.relative_to(src))
    (osp / "OspSystemStructure.xml").write_text(textwrap.dedent("""\
        <?xml version="1.0" encoding="utf-8"?>
        <OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure" version="0.1">
          <StartTime>0.0</StartTime><BaseStepSize>0.01</BaseStepSize><Algorithm>fixedStep</Algorithm>
          <Simulators><Simulator name="dq" source="Dahlquist.fmu"><InitialValues>
            <InitialValue variable="k"><Real value="-1.0"/></InitialValue></InitialValues></Simulator></Simulators>
        </OspSystemStructure>
    """))
    done = _python(LIBCOSIM, str(osp), env={**os.environ, "TMPDIR": str(tmp_path)})
    assert done.returncode == -6, (done.returncode, done.stdout, done.stderr[-2000:])
    assert "what():  Model error: k must be >= 0" in done.stderr


ECOS = """
    import sys
    from cosim.interop.crosscheck import load_tbb
    load_tbb()
    from ecospy import EcosSimulation
    simulation = EcosSimulation(step_size=2e-4, ssp_path=sys.argv[1])
    print("init:", simulation.init(0.0, "initial"))
    for _ in range(3):
        simulation.step(1)
    print("J:", simulation.get_real("stage::x.J"), "position:", simulation.get_real("stage::x.position"))
    simulation.terminate()
    simulation.free()
    print("freed", flush=True)
    import os
    os._exit(0)      # past pythonfmu's exit-time double free (cosim/master/fmi/pythonfmu_exit.py): 1 run in 4
                     # under xdist died there with "corrupted double-linked list", after the free had gone fine
"""


@pytest.mark.slow
def test_ecos_ignores_the_failure_and_frees_the_instance_without_crashing(bad_exported, tmp_path):
    ssp, _ = bad_exported
    done = _python(ECOS, str(ssp), env={**os.environ, "TMPDIR": str(tmp_path)})
    assert done.returncode == 0, (done.stdout, done.stderr[-2000:])
    lines = done.stdout.splitlines()        # every call after the failure refused: the values are none of the FMU's
    assert lines[0] == "init: True" and lines[1].startswith("J: ") and lines[2] == "freed"
    assert "invalid parameter" not in done.stdout + done.stderr


FREE_AFTER_FATAL = """
    import os, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(sys.argv[1])
    unzipped = extract(sys.argv[1])
    j = {v.name: v.valueReference for v in md.modelVariables}["x.J"]
    for n in range(3):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="XYStage", instanceName=f"s{n}")
        fmu.instantiate()
        fmu.setReal([j], [float(sys.argv[2])])
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        try:
            fmu.exitInitializationMode()
        except Exception as exc:
            print(exc)
        try:
            fmu.fmi2Terminate(fmu.component)
        except Exception as exc:
            print("terminate:", exc.status)
        fmu.fmi2FreeInstance(fmu.component)
    import gc
    gc.collect()
    print("freed", flush=True)
    os._exit(0)      # past pythonfmu's exit-time double free (cosim/master/fmi/pythonfmu_exit.py)
"""


def test_a_host_that_frees_the_instance_after_fatal_survives_it(stage_fmu):
    """fmi2Terminate and fmi2FreeInstance after the failed fmi2ExitInitializationMode, three instances: the
    termination is refused (3: fmi2Error), the host goes on.  pythonfmu's runtime has released the slave; the
    guard layer never calls it for that instance again, so freeing it touches no freed memory."""
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(FREE_AFTER_FATAL), str(stage_fmu), "-1.0"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.count("fmi2ExitInitializationMode failed with status 3 (error)") == 3
    assert done.stdout.count("terminate: 3") == 3 and done.stdout.splitlines()[-1] == "freed"


@pytest.mark.skipif(shutil.which("fmusim") is None,
                    reason="fmusim is not installed: it is not on PyPI, and the Reference FMUs in shared/fixtures "
                           "carry only each model's sources, not fmusim's")
def test_fmusim_fails_the_run(stage_fmu, tmp_path):
    done = subprocess.run(["fmusim", "--start-value", "x.J", "-1", "--stop-time", "0.1", str(stage_fmu)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode != 0 and REASON in done.stdout + done.stderr
