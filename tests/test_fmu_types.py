"""Integer and Boolean variables through the master: connections, sources, record, and what is refused.

The C test FMU ``tests/c_fmus/stair.c``: ``counter`` (Integer output) counts whole seconds, ``ended`` (Boolean
output); the inputs ``level`` (Integer) and ``enable`` (Boolean) are latched by each step into
``twice_level`` (2 * level) and ``enabled``.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import warm_command
from c_fmus.build import build_stair, compiler

pytestmark = [pytest.mark.skipif(compiler() is None, reason="no C compiler (cc or gcc) on this machine"),
              pytest.mark.slow]          # a command-line run each, about 2 s


@pytest.fixture(scope="module")
def stair(tmp_path_factory) -> Path:
    return build_stair(tmp_path_factory.mktemp("stair"))


def run(tmp_path: Path, body: str) -> subprocess.CompletedProcess:
    path = tmp_path / "types.yaml"
    path.write_text("name: types\nduration: 4\nstep: 0.5\ncoupling: jacobi\n" + body)
    return warm_command.run(["run", str(path), "--out", str(tmp_path / "out")], timeout=120)


def test_integer_and_boolean_values_flow_through_connections_sources_and_record(stair, tmp_path):
    done = run(tmp_path, f"""system:
  instances:
    - {{name: a, fmu: {stair}}}
    - {{name: b, fmu: {stair}}}
  connections: [a.counter -> b.level]
  sources:
    - {{name: level.a, target: a.level, signal: {{kind: constant, value: 3.6}}}}
    - {{name: enable.b, target: b.enable, signal: {{kind: step, time: 1.0, before: 0, after: 0.3}}}}
record: [b.twice_level, b.enabled, a.twice_level, a.ended]
""")
    assert done.returncode == 0, done.stderr
    frame = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    t = frame["time"].to_numpy()
    assert np.array_equal(frame["a.counter"], np.floor(t))                  # an Integer output, read exactly
    # Jacobi: b's step from t gets a's counter at t; b latches 2 * level at the step's end
    assert np.array_equal(frame["b.twice_level"], np.r_[0, 2 * np.floor(t[:-1])])
    assert (frame["a.twice_level"].iloc[1:] == 8).all()                     # 3.6 rounds to 4 at the FMU
    # 0.3 is not 0: true from the step at 1 s on, latched at the step's end
    assert np.array_equal(frame["b.enabled"], (t > 1.0).astype(float)) and (frame["a.ended"] == 0).all()


def test_an_integer_output_is_recorded_as_fmpy_reads_it(stair, tmp_path):
    import fmpy

    done = run(tmp_path, f"system:\n  instances:\n    - {{name: s, fmu: {stair}}}\nrecord: [s.counter, s.x, s.ended]\n")
    assert done.returncode == 0, done.stderr
    ours = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    theirs = fmpy.simulate_fmu(str(stair), stop_time=4, output_interval=0.5, output=["counter", "x", "ended"])
    assert np.array_equal(ours["time"], theirs["time"])
    for name in ("counter", "x", "ended"):
        assert np.array_equal(ours[f"s.{name}"], theirs[name].astype(float)), name


@pytest.mark.parametrize("connection, message", [
    ("a.x -> b.level", "connection a.x -> b.level: a.x is Real, b.level is Integer; a connection joins variables "
                       "of the same type"),
    ("{from: a.counter, to: b.level, approximation: linear}",
     "connection a.counter -> b.level: Integer values are held (zoh), not extrapolated: remove the approximation")])
def test_a_connection_of_mismatched_types_or_extrapolated_integers_is_refused(stair, tmp_path, connection, message):
    done = run(tmp_path, f"system:\n  instances:\n    - {{name: a, fmu: {stair}}}\n    - {{name: b, fmu: {stair}}}\n"
                         f"  connections: [{connection}]\n")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert message in done.stderr and not (tmp_path / "out").exists()


def test_a_string_parameter_of_a_python_fmu_is_recorded_as_its_text(faulty_fmu, tmp_path):
    done = run(tmp_path, f"system:\n  instances:\n    - {{name: f, fmu: {faulty_fmu}, parameters: {{fault: none}}}}\n"
                         f"record: [f.fault, f.x]\n")
    assert done.returncode == 0, done.stderr
    frame = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    assert list(frame["f.fault"]) == ["none"] * 9 and len(frame["f.x"]) == 9
