"""A built FMU runs in another host process without this repository on the path."""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

HOST = textwrap.dedent("""
    import importlib.abc, sys
    class RefuseProject(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "cosim" or name.startswith("cosim."):
                raise ImportError("the FMU must not need the cosim package")
    sys.meta_path.insert(0, RefuseProject())
    sys.path = [p for p in sys.path if p not in ("", ".")]
    import numpy as np
    from fmpy import simulate_fmu
    stage, controller, repo = sys.argv[1:4]
    r = simulate_fmu(stage, stop_time=0.01, step_size=1e-3, output=["x.position"],
                     input=np.array([(0.0, 1.0, 0.0, 0.0, 0.0)], dtype=[("time", float), ("x.i_q", float),
                                    ("x.T_L", float), ("y.i_q", float), ("y.T_L", float)]))
    c = simulate_fmu(controller, stop_time=0.01, step_size=1e-3, output=["i_q"],
                     input=np.array([(0.0, 1.0, 0.0, 0.0, 0.0)], dtype=[("time", float), ("reference_position", float),
                                    ("reference_velocity", float), ("position", float), ("velocity", float)]))
    from_repo = sorted(m.__name__ for m in list(sys.modules.values())
                       if (getattr(m, "__file__", None) or "").startswith(repo)
                       and "/.venv/" not in (m.__file__ or ""))
    print(float(r["x.position"][-1]), float(c["i_q"][-1]), from_repo, flush=True)
    import os
    os._exit(0)   # skip pythonfmu 0.7.0's exit-time double free (see cosim/master/fmi/pythonfmu_exit.py)
""")


def test_fmus_run_without_the_repository(stage_fmu, controller_fmu, tmp_path):
    proc = subprocess.run([sys.executable, "-c", HOST, str(stage_fmu), str(controller_fmu), str(REPO)],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    position, current, from_repo = proc.stdout.strip().splitlines()[-1].split(" ", 2)
    assert float(position) > 1.0 and float(current) > 0.0
    assert from_repo == "[]"
