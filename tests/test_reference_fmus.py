"""The FMI 2.0 Reference FMUs (native, linux64, BSD-2-Clause: ``../shared/fixtures/reference-fmus/``, from
the Modelica Association's Reference-FMUs project) in this master, against ``fmpy.simulate_fmu``: FMUs that
nobody here wrote, Integer, Boolean and Enumeration variables included."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import warm_command
from conftest import REFERENCE_FMUS

REFERENCE = REFERENCE_FMUS
pytestmark = [pytest.mark.skipif(not REFERENCE.is_dir(), reason=f"needs the Reference FMUs ({REFERENCE})"),
              pytest.mark.slow]                 # a command-line run each


def run(tmp_path: Path, name: str, duration: float, step: float, record: list[str], sources: str = "") -> pd.DataFrame:
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"name: {name}\nduration: {duration}\nstep: {step}\nsystem:\n  instances:\n"
                    f"    - {{name: m, fmu: {REFERENCE / (name + '.fmu')}}}\n{sources}"
                    f"record: [{', '.join('m.' + r for r in record)}]\n")
    done = warm_command.run(["run", str(path), "--out", str(tmp_path / name)], timeout=120)
    assert done.returncode == 0, done.stderr
    return pd.read_csv(tmp_path / name / "timeseries.csv")


@pytest.mark.parametrize("name, duration, step, outputs", [
    ("VanDerPol", 20.0, 1e-2, ["x0", "x1"]), ("Dahlquist", 10.0, 0.1, ["x"]), ("BouncingBall", 3.0, 1e-2, ["h", "v"])])
def test_a_reference_fmu_gives_fmpys_results_bit_for_bit(tmp_path, name, duration, step, outputs):
    import fmpy

    ours = run(tmp_path, name, duration, step, outputs)
    theirs = fmpy.simulate_fmu(str(REFERENCE / f"{name}.fmu"), stop_time=duration, output_interval=step,
                               output=outputs)
    assert len(ours) == len(theirs) == round(duration / step) + 1
    assert json.loads((tmp_path / name / "run.json").read_text())["stepping"] == "compiled"    # native FMUs in C
    assert np.array_equal(ours["time"], theirs["time"])
    for output in outputs:
        assert np.array_equal(ours[f"m.{output}"], theirs[output]), output


def test_the_feedthrough_fmu_passes_real_integer_boolean_and_enumeration_values_as_fmpy_does(tmp_path):
    import fmpy

    sources = "".join(f"    - {{name: in.{target}, target: m.{target}, signal: {{kind: step, time: 1.0, before: {a}, "
                      f"after: {b}}}}}\n" for target, a, b in (("Float64_continuous_input", 0.5, 2.5),
                                                            ("Int32_input", 1, 4.4), ("Boolean_input", 0, 1),
                                                            ("Enumeration_input", 1, 2)))
    outputs = ["Float64_continuous_output", "Int32_output", "Boolean_output", "Enumeration_output"]
    ours = run(tmp_path, "Feedthrough", 2.0, 0.5, outputs, "  sources:\n" + sources)
    inputs = np.array([(0.0, 0.5, 1, False, 1), (0.999999, 0.5, 1, False, 1), (1.0, 2.5, 4, True, 2),
                       (2.0, 2.5, 4, True, 2)],
                      dtype=[("time", float), ("Float64_continuous_input", float), ("Int32_input", np.int32),
                             ("Boolean_input", bool), ("Enumeration_input", np.int32)])
    theirs = fmpy.simulate_fmu(str(REFERENCE / "Feedthrough.fmu"), stop_time=2.0, output_interval=0.5,
                               input=inputs, output=outputs)
    assert np.array_equal(ours["time"], theirs["time"])
    for output in outputs:
        assert np.array_equal(ours[f"m.{output}"], theirs[output].astype(float)), (output, ours[f"m.{output}"],
                                                                                   theirs[output])
    # the inputs at each step's start come out at its end: the jump at 1 s shows at 1.5 s; 4.4 goes in as 4
    assert list(ours["m.Int32_output"]) == [1, 1, 1, 4, 4]
