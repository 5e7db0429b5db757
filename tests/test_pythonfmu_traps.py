"""Each pythonfmu 0.7.0 trap, reproduced on this machine, and the project's way around it.

The probes run in subprocesses: the traps crash or poison the interpreter they run in.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from cosim.fmu_build import FmuSource, build_fmu
from cosim.master.fmi.archive import FmuArchive

SLAVES = Path(__file__).parent / "slaves"

RUNNER = textwrap.dedent("""
    import json, sys
    from fmpy import read_model_description, extract
    from fmpy.fmi2 import FMU2Slave
    from cosim.master.fmi.instance import FmuArchive, FmuInstance
    import tempfile
    path, mode = sys.argv[1], int(sys.argv[2])
    inst = FmuInstance("probe", FmuArchive.open(path, tempfile.mkdtemp()))
    inst.instantiate()
    inst.set_values({"mode": mode})
    inst.setup(0.0, None); inst.enter_initialization_mode(); inst.exit_initialization_mode()
    status = "ok"
    try:
        inst.do_step(0.0, 0.1)
    except Exception as exc:
        status = str(exc).splitlines()[0]
    inst.close()
    print(json.dumps({"status": status, "messages": [m[2] for m in inst.messages]}))
""")


@pytest.fixture(scope="module")
def probe_fmu(tmp_path_factory) -> Path:
    return build_fmu(FmuSource("TrapProbe", "trap_probe_slave.py", SLAVES), tmp_path_factory.mktemp("probe"))


def _run(fmu: Path, mode: int) -> dict:
    proc = subprocess.run([sys.executable, "-c", RUNNER, str(fmu), str(mode)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_unguarded_exception_is_an_error_and_guarded_one_is_a_discard_with_traceback(probe_fmu):
    """pythonfmu's runtime answers an unguarded exception with fmi2Fatal (and releases the slave); the FMU's guard
    layer (fmus/fmi2_guard.c) reports fmi2Error, as the other instances go on, says so in a warning, and refuses
    the instance's further calls but fmi2FreeInstance."""
    fatal = _run(probe_fmu, 2)
    assert "status 3 (error)" in fatal["status"]
    assert any("fmi2DoStep failed: the FMU's runtime released this instance" in m for m in fatal["messages"])
    guarded = _run(probe_fmu, 1)
    assert "status 2 (discard)" in guarded["status"]
    assert any("Traceback" in m and "probe failure at 100%" in m for m in guarded["messages"])


def test_log_percent_is_garbled_raw_and_intact_when_escaped(probe_fmu):
    message = "progress 100% done, ratio 5%d %%"
    assert message in _run(probe_fmu, 3)["messages"]
    assert message not in _run(probe_fmu, 4)["messages"]     # printf ate the %


def test_same_module_name_in_two_fmus_runs_the_first_ones_code(tmp_path):
    """pythonfmu #228, reproduced: two FMUs bundling a helper called ``helper`` share it."""
    from pythonfmu import FmuBuilder

    fmus = []
    for value in (1.0, 2.0):
        src = tmp_path / f"src{int(value)}"
        src.mkdir()
        (src / "helper.py").write_text(f"VALUE = {value}\n")
        (src / f"probe{int(value)}.py").write_text(textwrap.dedent(f"""
            from pythonfmu import Fmi2Slave, Fmi2Causality, Real
            import helper
            class Probe{int(value)}(Fmi2Slave):
                def __init__(self, **kwargs):
                    super().__init__(**kwargs)
                    self.y = 0.0
                    self.register_variable(Real("y", causality=Fmi2Causality.output))
                def do_step(self, t, h):
                    self.y = helper.VALUE
                    return True
        """))
        fmus.append(FmuBuilder.build_FMU(src / f"probe{int(value)}.py", dest=tmp_path,
                                         project_files=[src / "helper.py"]))
    script = textwrap.dedent("""
        import sys
        from fmpy import simulate_fmu
        print([float(simulate_fmu(f, stop_time=0.1, step_size=0.1, output=["y"])["y"][-1]) for f in sys.argv[1:]],
              flush=True)
        import os
        os._exit(0)   # skip pythonfmu 0.7.0's exit-time double free (see cosim/master/fmi/pythonfmu_exit.py)
    """)
    proc = subprocess.run([sys.executable, "-c", script, *map(str, fmus)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "[1.0, 1.0]"   # the second FMU ran the first one's helper


#: the smallest host that shows the trap: one pythonfmu instance made and freed through ctypes, then exit (or
#: release first).  It imports nothing but ctypes (and pythonfmu_exit): under valgrind every import is slow, and
#: a host running the stage FMU through fmpy.simulate_fmu (numpy and all) took three times as long (15 s a run
#: against 5 s).  The test extracts the FMU, outside valgrind.
EXIT_HOST = textwrap.dedent("""
    import ctypes, sys
    library, resources, guid, mode = sys.argv[1:]
    LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
    ALLOCATE = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t)
    FREE = ctypes.CFUNCTYPE(None, ctypes.c_void_p)
    class Callbacks(ctypes.Structure):
        _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOCATE), ("freeMemory", FREE),
                    ("stepFinished", ctypes.c_void_p), ("componentEnvironment", ctypes.c_void_p)]
    libc = ctypes.CDLL(None)
    libc.calloc.restype, libc.calloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t, ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    callbacks = Callbacks(LOGGER(lambda *_: None), ALLOCATE(libc.calloc), FREE(libc.free), None, None)
    fmu = ctypes.CDLL(library)
    fmu.fmi2Instantiate.restype = ctypes.c_void_p
    fmu.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                    ctypes.POINTER(Callbacks), ctypes.c_int, ctypes.c_int]
    fmu.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
    instance = fmu.fmi2Instantiate(b"probe", 1, guid.encode(), resources.encode(), ctypes.byref(callbacks), 0, 0)
    assert instance, "fmi2Instantiate failed"
    fmu.fmi2FreeInstance(instance)
    if mode == "released":
        from cosim.master.fmi import pythonfmu_exit
        assert pythonfmu_exit.release_all() == 1
""")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind to see the use after free")
def test_exit_time_double_release_is_reproduced_and_avoided(probe_fmu, tmp_path):
    """pythonfmu 0.7.0 frees its interpreter state twice at process exit; cosim resets it first, and so does each
    FMU's guard layer (an exit hook registered after the runtime's destructors, so it runs before them).

    The corruption aborts only some runs ("corrupted double-linked list"), so the test
    looks at it directly: valgrind sees finalizePythonInterpreter read freed memory.
    Every pythonfmu FMU carries the same export library, so the trap probe's instance shows it.
    """
    from cosim.fmu_guard import runtime_name

    archive = FmuArchive.open(probe_fmu, tmp_path)
    guard = archive.unzip_dir / archive.binary
    runtime = guard.with_name(runtime_name(archive.model_description.coSimulation.modelIdentifier))

    def invalid_reads_in_finalizer(mode: str, library: Path = runtime) -> int:
        host_arguments = [str(library), (archive.unzip_dir / "resources").as_uri(), archive.model_description.guid]
        log = tmp_path / f"{mode}_{library.name}.log"
        # --undef-value-errors=no: a read of freed memory is an addressability error, which memcheck still
        # reports; not tracking undefined values makes each run about twice as fast.  --leak-check=no: no
        # leak search of the whole heap at exit, which the count does not read
        proc = subprocess.run(["valgrind", "--undef-value-errors=no", "--leak-check=no", f"--log-file={log}",
                               sys.executable, "-c", EXIT_HOST, *host_arguments, mode],
                              capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHONMALLOC": "malloc"})
        assert proc.returncode == 0, proc.stderr
        return log.read_text().count("finalizePythonInterpreter")

    assert invalid_reads_in_finalizer("plain") > 0                 # pythonfmu's runtime alone: the trap
    assert invalid_reads_in_finalizer("released") == 0              # the master's release before exit
    assert invalid_reads_in_finalizer("plain", guard) == 0          # the FMU as built: its guard releases it
