"""Units: every physical variable of the four FMUs has one (defined in SI base units), names form a tree, a
connection of two units is refused, and timeseries.parquet carries each column's unit."""
from __future__ import annotations

import subprocess
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import warm_command
from conftest import REPO, SCENARIOS
from fmpy import read_model_description

from cosim.atomic_files import write_parquet_chunks
from cosim.errors import FmuError
from cosim.fmu_build import FMU_SOURCES, FmuSource, _check_names, build_fmu, fmu_path
from cosim.master.series import FrameSeries
from cosim.runs.cosimulation import simulate
from cosim.runs.run_files import write_results
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides

#: a sample of each FMU's variables and the unit it must have (None: a plain number)
EXPECTED = {
    "XYStage": {"x.position": "rad", "y.velocity": "rad/s", "x.i_q": "A", "y.T_L": "N.m", "x.Kt": "N.m/A",
                "x.J": "kg.m2", "y.B": "N.m.s/rad", "x.Fc": "N.m", "y.Fs": "N.m", "x.vs": "rad/s",
                "x.Kv": "N.m.s/rad", "x.sgn_epsilon": "rad/s", "x.position_start": "rad",
                "y.velocity_start": "rad/s", "max_internal_step": "s", "integrator": None},
    "AdaptiveFuzzyController": {"reference_position": "rad", "reference_velocity": "rad/s", "position": "rad",
                                "velocity": "rad/s", "i_q": "A", "theta[7]": "A", "theta_start[36]": "A",
                                "k1": None, "r": None, "q12": None, "fuzzy_inputs": None},
    "PidController": {"position": "rad", "velocity": "rad/s", "i_q": "A", "kp": "A/rad", "ki": "A/(rad.s)",
                      "kd": "A.s/rad", "integral": "rad.s"},
    "TrajectoryGenerator": {"x.position": "rad", "y.velocity": "rad/s", "x.T_L": "N.m",
                            "x.reference.amplitude": "rad", "y.disturbance.value": "N.m",
                            "x.disturbance.before": "N.m", "y.reference.time": "s",
                            "x.disturbance.angular_frequency": "rad/s", "y.disturbance.phase": "rad",
                            "x.reference.kind": None},
}
#: the Real variables that are plain numbers: the adaptive fuzzy controller's design parameters, nothing else
UNITLESS_REALS = {"AdaptiveFuzzyController": {"k1", "k2", "r", "q11", "q12", "q22"}}
#: kg, m, s, A, rad exponents of some units
BASE = {"N.m": (1, 2, -2, 0, 0), "N.m.s/rad": (1, 2, -1, 0, -1), "N.m/A": (1, 2, -2, -1, 0), "kg.m2": (1, 2, 0, 0, 0),
        "rad/s": (0, 0, -1, 0, 1), "A/(rad.s)": (0, 0, -1, 1, -1), "A": (0, 0, 0, 1, 0)}


@pytest.mark.parametrize("model", sorted(EXPECTED))
def test_every_physical_variable_has_its_unit_and_every_unit_its_si_definition(fmu_dir, model):
    md = read_model_description(str(fmu_path(model, fmu_dir)), validate=True)      # fmpy's FMI 2.0 schema
    units = {v.name: v.unit for v in md.modelVariables}
    assert {name: units[name] for name in EXPECTED[model]} == EXPECTED[model]
    unitless = {v.name for v in md.modelVariables if v.type == "Real" and v.unit is None}
    assert unitless == UNITLESS_REALS.get(model, set())
    defined = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert set(defined) == {u for u in units.values() if u is not None}            # each used unit, no other
    for name, exponents in BASE.items():
        if name in defined:
            b = defined[name]
            assert (b.kg, b.m, b.s, b.A, b.rad) == exponents, name


@pytest.mark.parametrize("model", sorted(EXPECTED))
def test_no_variable_name_is_both_a_leaf_and_a_prefix(fmu_dir, model):
    names = {v.name for v in read_model_description(str(fmu_path(model, fmu_dir))).modelVariables}
    prefixes = {".".join(name.split(".")[:k]) for name in names for k in range(1, name.count(".") + 1)}
    assert not names & prefixes, sorted(names & prefixes)
    assert len(names) > 8


def test_the_build_refuses_a_name_that_is_a_leaf_and_a_prefix():
    root = ElementTree.fromstring('<fmiModelDescription><ModelVariables><ScalarVariable name="x.disturbance"/>'
                                  '<ScalarVariable name="x.disturbance_2"/><ScalarVariable name="x.disturbance.kind"/>'
                                  '</ModelVariables></fmiModelDescription>')
    with pytest.raises(FmuError, match=r"^G.fmu: variable 'x.disturbance' is both a variable and the prefix of "
                                       r"'x.disturbance.kind'; rename one so that the names form a tree$"):
        _check_names(root, "G.fmu")


def test_the_shipped_builds_are_the_fmu_sources():
    assert sorted(s.model_name for s in FMU_SOURCES) == sorted(EXPECTED)


def test_parquet_fields_carry_their_units_in_every_row_group(tmp_path):
    frame = pd.DataFrame({"time": np.arange(5000) * 1e-3, "a.x": np.arange(5000.0), "plain": np.ones(5000)})
    path = write_parquet_chunks(tmp_path / "t.parquet", FrameSeries(frame).chunks(2000), {"time": "s", "a.x": "rad"})
    schema = pq.read_schema(path)
    assert [(f.metadata or {}).get(b"unit") for f in schema] == [b"s", b"rad", None]
    assert pq.ParquetFile(path).num_row_groups == 3 and pd.read_parquet(path).equals(frame)


def test_the_built_in_system_s_parquet_columns_carry_the_fmus_units(fmu_dir, tmp_path):
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.01)
    result = simulate(scenario, fmu_dir)
    write_results(result, tmp_path)
    schema = pq.read_schema(tmp_path / "timeseries.parquet")
    units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in schema}
    assert units == {"time": "s", "stage.x.position": "rad", "stage.x.velocity": "rad/s", "stage.y.position": "rad",
                     "stage.y.velocity": "rad/s", "controller_x.i_q": "A", "controller_y.i_q": "A",
                     "reference.x.position": "rad", "reference.x.velocity": "rad/s", "disturbance.x": "N.m",
                     "reference.y.position": "rad", "reference.y.velocity": "rad/s", "disturbance.y": "N.m"}
    assert pd.read_parquet(tmp_path / "timeseries.parquet").equals(result.results)


@pytest.fixture(scope="module")
def integrator_fmu(tmp_path_factory) -> Path:
    """A slave without units (``tests/slaves/integrator_slave.py``)."""
    return build_fmu(FmuSource("Integrator", "integrator_slave.py", REPO / "tests" / "slaves"),
                     tmp_path_factory.mktemp("integrator"))


def run(tmp_path: Path, stage: Path, integrator: Path, body: str) -> subprocess.CompletedProcess:
    path = tmp_path / "units.yaml"
    path.write_text(f"name: units\nduration: 0.01\nstep: 1.0e-3\nsystem:\n  instances:\n"
                    f"    - {{name: a, fmu: {stage}}}\n    - {{name: b, fmu: {stage}}}\n"
                    f"    - {{name: i, fmu: {integrator}}}\n" + body)
    return warm_command.run(["run", str(path), "--out", str(tmp_path / "out")], timeout=120)


@pytest.mark.slow          # builds an FMU, then a command-line run each
def test_a_connection_of_two_units_is_refused_naming_both(stage_fmu, integrator_fmu, tmp_path):
    done = run(tmp_path, stage_fmu, integrator_fmu, "  connections: [a.x.position -> b.x.i_q]\n")
    assert done.returncode == 2 and not (tmp_path / "out").exists()
    assert done.stderr.strip().endswith("connection a.x.position -> b.x.i_q: a.x.position is in rad, b.x.i_q is "
                                        "in A; a connection joins variables of the same unit (or one without a "
                                        "unit)"), done.stderr


@pytest.mark.slow
def test_a_side_without_a_unit_joins_any_and_a_source_s_column_gets_its_target_s_unit(stage_fmu, integrator_fmu,
                                                                                          tmp_path):
    done = run(tmp_path, stage_fmu, integrator_fmu, """  connections: [a.x.position -> i.u, i.x -> b.x.i_q]
  sources:
    - {name: push, target: a.x.i_q, signal: {kind: constant, value: 2.0}}
record: [a.x.velocity, b.x.position]
""")
    assert done.returncode == 0, done.stderr
    out = tmp_path / "out"
    units = {f.name: (f.metadata or {}).get(b"unit") for f in pq.read_schema(out / "timeseries.parquet")}
    assert units == {"time": b"s", "a.x.position": b"rad", "i.x": None, "push": b"A", "a.x.velocity": b"rad/s",
                     "b.x.position": b"rad"}
    frame = pd.read_csv(out / "timeseries.csv")
    pd.testing.assert_frame_equal(pd.read_parquet(out / "timeseries.parquet"), frame, check_dtype=False, rtol=0)
    assert frame["a.x.velocity"].iloc[-1] > 0 and (frame["push"] == 2.0).all()     # the current drives the axis


@pytest.mark.slow          # a co-simulation and a monolithic solve each
@pytest.mark.parametrize("scenario_file, record", [("paper_circle.yaml", "controller_x.theta[3]"),
                                                   ("csv_trajectory.yaml", "controller_y.integral")])
def test_the_monolithic_run_s_parquet_carries_the_units_the_fmus_declare(fmu_dir, tmp_path, scenario_file, record):
    """The monolithic model reads no FMU: its units come from the tables the FMUs are built from."""
    from cosim.runs.monolithic_run import simulate_monolithic

    scenario = load_scenario(SCENARIOS / scenario_file)
    scenario = with_overrides(scenario, duration=0.01, record=(*scenario.record, record))
    units = {}
    for kind, result in (("cosim", simulate(scenario, fmu_dir)), ("monolithic", simulate_monolithic(scenario))):
        write_results(result, tmp_path / kind)
        units[kind] = {f.name: (f.metadata or {}).get(b"unit", b"").decode()
                       for f in pq.read_schema(tmp_path / kind / "timeseries.parquet")}
    assert units["monolithic"] == units["cosim"]
    assert units["monolithic"][record] == ("A" if "theta" in record else "rad.s")
    assert units["monolithic"]["disturbance.x"] == "N.m" and units["monolithic"]["time"] == "s"
