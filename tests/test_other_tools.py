"""The FMUs in other FMI tools: the generator alone in FMPy, SSP and OSP export, libcosim, Ecos and FMPy's SSP master."""
from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import tempfile
import textwrap
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest
import warm_command
from conftest import SCENARIOS
from fmpy import read_model_description, simulate_fmu
from fmpy.ssp.ssd import read_ssd

from cosim.errors import CosimError
from cosim.fmu_build import fmu_path
from cosim.interop.crosscheck import crosscheck, fmpy_parameter_set, load_tbb, run_master
from cosim.interop.export import GENERATOR, standalone_system, write_osp, write_ssp
from cosim.master.system_spec import SystemSpec
from cosim.models.signals import Sinusoid, Step
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides
from cosim.xy.names import POSITIONS

pytest.importorskip("libcosimpy", reason="make test installs libcosimpy (the 'tools' extra)")
load_tbb()                                       # ecospy's library needs it loaded first
pytest.importorskip("ecospy", reason="make test installs ecospy and tbb (the 'tools' extra)")


THETA_START = 0.05


@pytest.fixture(scope="module")
def exported(fmu_dir, tmp_path_factory):
    """paper_circle with theta_start 0.05: start values that each tool must apply (libcosim's SSP loader sets
    only parameters and inputs)."""
    out = tmp_path_factory.mktemp("export")
    text = (SCENARIOS / "paper_circle.yaml").read_text()
    assert "  theta_start: 0\n" in text
    (out / "paper_circle.yaml").write_text(text.replace("  theta_start: 0\n", f"  theta_start: {THETA_START}\n"))
    scenario = with_overrides(load_scenario(out / "paper_circle.yaml"), duration=0.4, coupling="jacobi")
    system = standalone_system(scenario, fmu_dir)
    return scenario, system, write_ssp(system, scenario, out / "paper_circle.ssp"), \
        write_osp(system, scenario, out / "osp").parent


def test_the_generator_runs_alone_in_fmpy_and_gives_the_signals_of_the_sources(fmu_dir):
    start = {"x.reference.kind": 1, "x.reference.amplitude": 0.7, "x.reference.angular_frequency": 2.0,
             "x.reference.phase": 0.3, "x.reference.offset": 0.1,
             "y.disturbance.kind": 2, "y.disturbance.time": 0.25, "y.disturbance.before": -1.0,
             "y.disturbance.value": 10.0}
    result = simulate_fmu(str(fmu_path("TrajectoryGenerator", fmu_dir)), stop_time=0.5, step_size=0.01,
                          output_interval=0.01, start_values=start,
                          output=["x.position", "x.velocity", "y.T_L", "y.position"])
    t = result["time"]
    sine, step = Sinusoid(0.7, 2.0, 0.3, 0.1), Step(0.25, -1.0, 10.0)
    assert result["x.position"] == pytest.approx([sine.value(s) for s in t], abs=1e-15)
    assert result["x.velocity"] == pytest.approx([sine.derivative(s) for s in t], abs=1e-15)
    assert list(result["y.T_L"]) == [step.value(s) for s in t]
    assert not result["y.position"].any()                      # kind 0, value 0


def test_the_standalone_system_replaces_every_source_by_the_generator(exported):
    scenario, system, _, _ = exported
    assert system.sources == () and system.instances[0].name == GENERATOR
    fed = {str(c.target) for c in system.connections if c.source.instance == GENERATOR}
    assert fed == {"controller_x.reference_position", "controller_x.reference_velocity", "stage.x.T_L",
                   "controller_y.reference_position", "controller_y.reference_velocity", "stage.y.T_L"}
    params = system.instances[0].parameters
    assert params["x.reference.phase"] == pytest.approx(math.pi / 2) and params["x.disturbance.value"] == 10.0


def test_the_ssp_is_byte_reproducible_whatever_the_fmus_file_dates(exported, tmp_path):
    import os
    import shutil
    from pathlib import Path

    scenario, system, ssp, _ = exported
    with zipfile.ZipFile(ssp) as z:
        assert {info.date_time for info in z.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    moved = tmp_path / "fmus"
    moved.mkdir()
    for spec in system.instances:
        copy = moved / Path(spec.fmu).name
        if not copy.exists():
            shutil.copy(spec.fmu, copy)
            os.utime(copy, (1.0e9, 1.0e9))                      # other file dates than the build's
    elsewhere = dataclasses.replace(system, instances=tuple(dataclasses.replace(i, fmu=moved / Path(i.fmu).name)
                                                            for i in system.instances))
    again = write_ssp(elsewhere, scenario, tmp_path / "again.ssp")
    assert again.read_bytes() == ssp.read_bytes()


def test_the_ssp_validates_and_holds_the_system(exported):
    scenario, system, ssp, _ = exported
    ssd = read_ssd(str(ssp), validate=True)                     # FMPy's SSP schema
    assert [e.name for e in ssd.system.elements] == [i.name for i in system.instances]
    assert len(ssd.system.connections) == len(system.connections)
    with zipfile.ZipFile(ssp) as z:
        assert sorted(n for n in z.namelist() if n.startswith("resources/")) == [
            "resources/AdaptiveFuzzyController.fmu", "resources/TrajectoryGenerator.fmu", "resources/XYStage.fmu"]
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    experiment = root.find("{http://ssp-standard.org/SSP1/SystemStructureDescription}DefaultExperiment")
    assert float(experiment.get("stopTime")) == scenario.duration
    # OMSimulator's annotation of the root system, which it needs to load the file (the others ignore it)
    ssd, ssc = "{http://ssp-standard.org/SSP1/SystemStructureDescription}", "{http://ssp-standard.org/SSP1/SystemStructureCommon}"
    oms = "{https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd}"
    annotation = root.find(f"{ssd}System/{ssd}Annotations/{ssc}Annotation")
    assert annotation.get("type") == "org.openmodelica"
    master = annotation.find(f"{oms}Annotations/{oms}SimulationInformation/{oms}FixedStepMaster")
    assert master.get("description") == "oms-ma" and float(master.get("stepSize")) == scenario.step
    bound = {p.name: p.value for p in fmpy_parameter_set(ssp).parameters}
    for spec in system.instances:
        causality = {v.name: v.causality for v in read_model_description(str(spec.fmu)).modelVariables}
        for name, value in spec.parameters.items():
            assert float(bound[f"{spec.name}.{name}"]) == float(value)     # exact: repr of the double
            assert causality[name] == "parameter"     # libcosim's SSP loader skips any other ("Non-input causality")


def test_the_osp_file_names_the_step_the_values_and_the_connections(exported):
    scenario, system, _, osp = exported
    ns = {"o": "http://opensimulationplatform.com/MSMI/OSPSystemStructure"}
    root = ET.parse(osp / "OspSystemStructure.xml").getroot()
    assert float(root.find("o:BaseStepSize", ns).text) == scenario.step
    assert len(root.findall("o:Connections/o:VariableConnection", ns)) == len(system.connections)
    values = root.findall("o:Simulators/o:Simulator[@name='controller_y']/o:InitialValues/o:InitialValue", ns)
    assert {v.get("variable") for v in values} >= {"k1", "k2", "r", "fuzzy_inputs", "theta_start[36]"}
    assert not any(v.get("variable").startswith("theta[") for v in values)        # the state is not bound
    start = [float(v.find("o:Real", ns).get("value")) for v in values if v.get("variable").startswith("theta_start[")]
    assert start == [THETA_START] * 36
    assert sorted(p.name for p in osp.iterdir()) == ["AdaptiveFuzzyController.fmu", "OspSystemStructure.xml",
                                                     "TrajectoryGenerator.fmu", "XYStage.fmu"]


@pytest.mark.slow
def test_libcosim_on_both_files_ecos_and_fmpy_ssp_agree_with_this_master(exported, tmp_path, monkeypatch):
    """Same FMUs, same Jacobi semantics, theta_start 0.05: round-off apart.  FMPy starts every input at 0.0,
    so it is compared with our master started the same way; that start itself moves the result by about
    1.6e-3.  A tool that dropped the start values would be off by more than 1e-4 (checked below).
    No tool leaves a folder in the temp dir (Ecos leaves ecos_ssp_* of its own accord)."""
    scenario, system, ssp, osp = exported
    private = tmp_path / "tmp"
    private.mkdir()
    monkeypatch.setenv("TMPDIR", str(private))
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    table = crosscheck(system, scenario, ssp, osp).set_index("tool")
    assert list(private.iterdir()) == []
    steps = round(scenario.duration / scenario.step)
    for tool in ("libcosim", "libcosim-ssp", "ecos", "fmpy-ssp"):
        row = table.loc[tool]
        assert row["points"] == steps and row["time_offset"] < 1e-12 and row["agrees_until"] == pytest.approx(0.4)
        assert max(row[f"max_abs[{name}]"] for name in POSITIONS) < 1e-9, row
    start = table.loc["cosim (FMPy start)"]
    assert min(start[f"max_abs[{name}]"] for name in POSITIONS) > 1e-4
    zero = [dataclasses.replace(i, parameters={**i.parameters, **{f"theta_start[{k}]": 0.0 for k in range(1, 37)}})
            if i.name.startswith("controller") else i for i in system.instances]
    without = run_master(dataclasses.replace(system, instances=tuple(zero)), scenario).frame
    ours = run_master(system, scenario).frame
    assert min(np.max(np.abs(ours[name] - without[name])) for name in POSITIONS) > 1e-4   # the start values matter


def test_libcosim_ends_with_an_error_not_a_crash_when_a_controller_fails_mid_run(exported, tmp_path):
    """At t = 0.1 s the Y reference becomes NaN; controller_y's theta turns non-finite, the FMU refuses
    the step (fmi2Discard, with its message) and libcosim must stop with an error, not crash."""
    scenario, system, _, _ = exported
    generator = {**system.instances[0].parameters, "y.reference.kind": 2, "y.reference.time": 0.1,
                 "y.reference.before": 0.0, "y.reference.value": 12345.0}
    failing = SystemSpec((dataclasses.replace(system.instances[0], parameters=generator), *system.instances[1:]),
                         system.connections, ())
    osp = write_osp(failing, scenario, tmp_path / "osp").parent
    xml = osp / "OspSystemStructure.xml"
    xml.write_text(xml.read_text().replace('value="12345.0"', 'value="NaN"'))   # export refuses NaN itself
    script = textwrap.dedent(f"""
        import sys
        from cosim.interop.crosscheck import run_libcosim
        from cosim.errors import CosimError
        from cosim.scenario.scenario_loader import load_scenario
        from cosim.scenario.settings import with_overrides
        scenario = with_overrides(load_scenario({str(SCENARIOS / 'paper_circle.yaml')!r}), duration=0.4)
        try:
            run_libcosim({str(osp)!r}, scenario)
        except CosimError as exc:
            print("refused:", exc)
            sys.exit(0)
        print("no error")
        sys.exit(1)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, (done.returncode, done.stdout, done.stderr[-2000:])
    assert "refused: libcosim failed to simulate" in done.stdout
    assert "current_time: 100" in done.stdout                   # it stopped at 0.1 s (nanoseconds), mid-run
    log = done.stdout + done.stderr                             # libcosim logs to stdout
    assert "controller_y" in log and "theta became non-finite" in log


def test_export_refuses_what_the_generator_cannot_produce(fmu_dir, tmp_path):
    scenario = load_scenario(SCENARIOS / "circle_multirate.yaml")
    with pytest.raises(CosimError, match="export covers fixed, single-rate stepping"):
        standalone_system(scenario, fmu_dir)
    for name in ("friction_change", "noisy_measurement"):
        with pytest.raises(CosimError, match="time-varying stage parameters and measurement noise cannot be exported"):
            standalone_system(load_scenario(SCENARIOS / f"{name}.yaml"), fmu_dir)

    class Ramp:
        def value(self, t): return t
        def derivative(self, t): return 1.0
        def breakpoints(self, start, end): return ()

    odd = load_scenario(SCENARIOS / "paper.yaml").with_xy(references={"x": Ramp(), "y": Ramp()})
    with pytest.raises(CosimError, match="x.reference: a Ramp signal has no counterpart in the trajectory generator"):
        standalone_system(odd, fmu_dir)


@pytest.mark.slow
def test_cli_export_and_crosscheck(fmu_dir, tmp_path):
    args = [str(SCENARIOS / "paper_circle.yaml"), "--duration", "0.2", "--fmu-dir", str(fmu_dir)]
    done = warm_command.run(["export", *args, "--ssp", str(tmp_path / "s.ssp"),
                             "--osp", str(tmp_path / "osp")], timeout=300)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "s.ssp").is_file() and (tmp_path / "osp" / "OspSystemStructure.xml").is_file()
    done = warm_command.run(["crosscheck", *args, "--tools", "libcosim",
                             "--out", str(tmp_path / "cc")], timeout=300)
    assert done.returncode == 0, done.stderr
    assert "libcosim" in done.stdout and "fmpy-ssp" not in done.stdout
    done = warm_command.run(["export", *args], timeout=60)
    assert done.returncode == 2 and "nothing to export" in done.stderr and "Traceback" not in done.stderr


def test_an_unknown_tool_is_refused_with_the_close_name(tmp_path):
    with pytest.raises(CosimError, match=r"^unknown tool\(s\) ecoss; expected some of libcosim, libcosim-ssp, "
                                         r"fmpy-ssp, ecos; did you mean ecos\?$"):
        crosscheck(SystemSpec((), (), ()), None, tmp_path / "s.ssp", tmp_path, tools=["ecoss"])
