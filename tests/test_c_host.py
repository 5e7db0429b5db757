"""The FMUs in a host that is not Python: a C program (``tests/c_hosts/jacobi_host.c``) loads them by dlopen.

It runs the paper loop under Jacobi with the environment that ``cosim host-env`` prints and must give the
stage positions of ``cosim run --coupling jacobi`` bit for bit.  Without a C compiler the tests skip.
"""
from __future__ import annotations

import csv
import json
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest
import warm_command
from c_fmus.build import compiler
from c_hosts.host import build_host, read_points, write_system

from cosim.cli import main
from cosim.errors import CosimError
from cosim.interop import host_env
from cosim.master.system_spec import VariableRef
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides
from cosim.xy.names import POSITIONS
from cosim.xy.xy_system import build_system

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "paper_circle.yaml"
DURATION = 0.2


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    cc = compiler()
    if cc is None:
        pytest.skip("no C compiler (cc or gcc) on PATH: the C host cannot be built")
    return build_host(tmp_path_factory.mktemp("c_host"), cc)


def host_env_json(capsys) -> dict:
    assert main(["host-env", "--format", "json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_host_env_names_this_pythons_libpython_home_and_numpy(capsys):
    printed = host_env_json(capsys)
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    env = printed["environment"]
    assert printed["python"] == ".".join(map(str, sys.version_info[:3]))
    assert env["LD_PRELOAD"] == printed["libpython"]
    assert Path(env["LD_PRELOAD"]).is_file()
    assert Path(env["LD_PRELOAD"]).name == sysconfig.get_config_var("INSTSONAME") == f"libpython{version}.so.1.0"
    assert Path(env["PYTHONHOME"], "lib", f"python{version}") == Path(sysconfig.get_path("stdlib"))
    assert Path(env["PYTHONPATH"]) == Path(np.__file__).resolve().parents[1]


def test_host_env_prints_export_lines_by_default(capsys):
    env = host_env_json(capsys)["environment"]
    assert main(["host-env"]) == 0
    exports = [line for line in capsys.readouterr().out.splitlines() if not line.startswith("#")]
    assert exports == [f"export {name}={value}" for name, value in env.items()]


def test_host_env_refuses_a_python_without_a_shared_libpython(monkeypatch):
    config = {"LIBDIR": "/nowhere", "INSTSONAME": "libpython3.11.so.1.0", "LDLIBRARY": "libpython3.11.a"}
    monkeypatch.setattr(host_env.sysconfig, "get_config_var", config.get)
    with pytest.raises(CosimError) as error:
        host_env.host_environment()
    assert str(error.value) == (f"this Python ({sys.executable}) has no shared libpython (looked for "
                                f"/nowhere/libpython3.11.so.1.0): a C host cannot load the FMUs with it; use a "
                                f"Python built with --enable-shared")


def test_host_env_refuses_a_python_without_numpy(monkeypatch):
    find_spec = host_env.importlib.util.find_spec
    monkeypatch.setattr(host_env.importlib.util, "find_spec", lambda name: None if name == "numpy" else find_spec(name))
    with pytest.raises(CosimError) as error:
        host_env.host_environment()
    assert str(error.value) == f"numpy is not installed in this Python ({sys.executable}); the FMUs import it"


def test_without_the_host_environment_the_fmus_say_what_is_missing(host, fmu_dir, tmp_path):
    """No libpython preloaded, no PYTHONPATH: the FMU's guard layer loads libpython by its soname where the
    dynamic loader finds one (here the system's), whose Python then lacks the slaves' packages; where it finds
    none, the guard says so.  Either way fmi2Instantiate returns NULL with the reason, and the host goes on."""
    from cosim.fmu_guard import libpython_soname

    system, sources = write_system(*_jacobi_run(fmu_dir), tmp_path)
    done = subprocess.run([str(host), str(system), str(sources), str(tmp_path / "out.txt")],
                          capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"})
    assert done.returncode == 1 and "fmi2Instantiate returned NULL" in done.stderr
    cached = libpython_soname() in subprocess.run(["ldconfig", "-p"], capture_output=True, text=True).stdout
    expected = ("No module named 'numpy'" if cached else
                f"no Python in this process, and {libpython_soname()} cannot be loaded")
    assert expected in done.stderr, done.stderr


def _jacobi_run(fmu_dir: Path):
    """The system, step, duration and recorded positions of ``cosim run paper_circle --coupling jacobi``."""
    scenario = with_overrides(load_scenario(SCENARIO), coupling="jacobi", duration=DURATION)
    record = [VariableRef(*name.split(".", 1)) for name in POSITIONS]
    return build_system(scenario, fmu_dir), scenario.step, scenario.duration, record


@pytest.mark.slow
def test_the_c_host_runs_the_paper_loop_bit_for_bit_like_cosim_run_jacobi(host, fmu_dir, tmp_path):
    system, sources = write_system(*_jacobi_run(fmu_dir), tmp_path)
    out = tmp_path / "points.txt"
    # the environment is exactly what `cosim host-env` prints, applied by a POSIX shell
    shell = 'eval "$("$0" -m cosim host-env)" && exec "$@"'
    done = subprocess.run(["sh", "-c", shell, sys.executable, str(host), str(system), str(sources), str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    points = np.array(read_points(out))

    run = warm_command.run(["run", str(SCENARIO), "--coupling", "jacobi",
                            "--duration", str(DURATION), "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "run")],
                           timeout=120)
    assert run.returncode == 0, run.stderr
    with open(tmp_path / "run" / "timeseries.csv", newline="") as file:      # float(): exact for the shortest repr
        rows = list(csv.DictReader(file))
    expected = np.array([[float(row[name]) for name in ("time", *POSITIONS)] for row in rows])
    assert points.shape == expected.shape == (round(DURATION / 2e-4) + 1, 3)
    assert np.array_equal(points, expected), f"max difference {np.max(np.abs(points - expected)):.3g}"
    assert points[-1, 0] == DURATION and np.ptp(points[:, 1]) > 0.1          # the loop moved the stage
