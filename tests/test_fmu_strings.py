"""String variables through the master: connections, held values, record (CSV and Parquet), the export, and
what is refused.

The C test FMU ``tests/c_fmus/stair.c``: ``label`` (String output) is ``"<greeting> <counter>"`` (``greeting`` a
String parameter, ``counter`` the whole seconds), so it changes with time; ``note`` (String input) is latched by
each step into ``heard`` (String output).  FMPy 0.3.32's ``simulate_fmu`` records no String (its recorder
knows Real, Integer and Boolean only), so the texts are checked against the FMU driven through fmpy's
``FMU2Slave`` by hand.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import warm_command
from c_fmus.build import build_stair, compiler

from cosim.master.system_spec import Connection, InstanceSpec, SystemSpec, VariableRef

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler (cc or gcc) on this machine")

GREETING = 'hi, "you"\nthere é'       # a comma, quotes, a newline and a non-ASCII letter: CSV quoting and UTF-8


@pytest.fixture(scope="module")
def stair(tmp_path_factory) -> Path:
    return build_stair(tmp_path_factory.mktemp("stair"))


def scenario_text(stair: Path, body: str, duration: float = 3) -> str:
    return (f"name: strings\nduration: {duration}\nstep: 0.5\ncoupling: jacobi\nsystem:\n  instances:\n"
            f"    - {{name: a, fmu: {stair}, parameters: {{greeting: {json.dumps(GREETING)}}}}}\n"
            f"    - {{name: b, fmu: {stair}}}\n" + body)


WIRED = "  connections: [a.label -> b.note]\nrecord: [b.heard, a.counter]\n"


def run(tmp_path: Path, text: str, *args: str) -> subprocess.CompletedProcess:
    path = tmp_path / "strings.yaml"
    path.write_text(text)
    return warm_command.run([*args, str(path), *(["--out", str(tmp_path / "out")]
                                                                            if args == ("run",) else [])], timeout=120)


def by_hand(stair: Path, stop: float, step: float) -> dict[str, list]:
    """``a`` alone through fmpy's FMU2Slave: its label and counter at every communication point."""
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(stair))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(str(stair))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="Stair", instanceName="a")
    slave.instantiate()
    slave.setString([refs["greeting"]], [GREETING])
    slave.setupExperiment(startTime=0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    seen: dict[str, list] = {"label": [], "counter": []}
    for k in range(round(stop / step) + 1):
        if k:
            slave.doStep(currentCommunicationPoint=(k - 1) * step, communicationStepSize=step)
        seen["label"].append(slave.getString([refs["label"]])[0].decode("utf-8"))
        seen["counter"].append(float(slave.getInteger([refs["counter"]])[0]))
    slave.terminate()
    slave.freeInstance()
    return seen


@pytest.mark.slow             # a command-line run and an in-process one, about 3 s
def test_a_string_connection_and_record_give_text_columns_equal_to_the_fmu_driven_by_hand(stair, tmp_path):
    import fmpy

    done = run(tmp_path, scenario_text(stair, WIRED), "run")
    assert done.returncode == 0, done.stderr
    csv = pd.read_csv(tmp_path / "out" / "timeseries.csv", keep_default_na=False)
    expected = by_hand(stair, 3, 0.5)
    assert list(csv["a.label"]) == expected["label"] == [f"{GREETING} {int(t)}" for t in csv["time"]]
    # Jacobi: b's step from t gets a's label at t and latches it at the step's end; nothing heard at t = 0
    assert list(csv["b.heard"]) == ["", *expected["label"][:-1]]
    assert list(csv["a.counter"]) == expected["counter"]
    theirs = fmpy.simulate_fmu(str(stair), stop_time=3, output_interval=0.5, output=["counter", "label"],
                               start_values={"greeting": GREETING})
    assert np.array_equal(csv["a.counter"], theirs["counter"].astype(float))    # the numbers as FMPy records them
    table = pq.read_table(tmp_path / "out" / "timeseries.parquet")
    assert pa.types.is_large_string(table.schema.field("a.label").type) or pa.types.is_string(
        table.schema.field("a.label").type)
    assert table.column("b.heard").to_pylist() == list(csv["b.heard"])
    assert table.schema.field("time").metadata == {b"unit": b"s"}

    from cosim.runs.cosimulation import simulate
    from cosim.scenario.scenario_loader import load_scenario

    in_process = simulate(load_scenario(tmp_path / "strings.yaml")).results           # the in-process run: the same
    pd.testing.assert_frame_equal(in_process.reset_index(drop=True), table.to_pandas(), check_dtype=False)


@pytest.mark.parametrize("connection, message", [
    ("a.label -> b.u", "connection a.label -> b.u: a.label is String, b.u is Real; a connection joins variables "
                       "of the same type"),
    ("a.x -> b.note", "connection a.x -> b.note: a.x is Real, b.note is String; a connection joins variables "
                      "of the same type"),
    ("{from: a.label, to: b.note, approximation: linear}",
     "connection a.label -> b.note: String values are held (zoh), not extrapolated: remove the approximation")])
@pytest.mark.parametrize("command", ["run", "check"])
@pytest.mark.slow             # a command-line run each, about 2 s
def test_a_string_connection_to_a_number_or_extrapolated_is_refused_at_its_key(stair, tmp_path, connection, message,
                                                                                command):
    done = run(tmp_path, scenario_text(stair, f"  connections:\n    - {connection}\n"), command)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert f"strings.yaml: line 10, column 7: system.connections[0]: {message}\n" in done.stderr
    assert not (tmp_path / "out").exists()


def test_a_source_into_a_string_input_is_refused_with_the_reason(stair, tmp_path):
    done = run(tmp_path, scenario_text(stair, "  sources:\n    - {name: n, target: b.note, signal: {kind: constant, "
                                              "value: 1}}\n"), "run")
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert ("source 'n' to b.note: variable is String; a numeric signal feeds a Real, Integer or Boolean variable "
            "(give the source a table of texts: points with text values, or a CSV column of texts; set a String as "
            "a parameter, or connect a String output to it)") in done.stderr


def test_noise_on_a_string_connection_is_refused():
    from cosim.master.connections import connection_problem
    from cosim.models.signals import Constant

    text = SimpleNamespace(type="String", unit=None, declaredType=None)
    c = Connection(VariableRef("a", "label"), VariableRef("b", "note"), perturbation=Constant(1.0))
    assert connection_problem(c, text, text) == ("connection a.label -> b.note: String values are texts: no signal "
                                                 "can be added to them")
    assert connection_problem(Connection(c.source, c.target), text, text) is None


def test_the_step_wise_api_reads_pins_and_releases_a_string_input(stair):
    from cosim.master.algorithms.fixed_step import Jacobi
    from cosim.master.execution import Execution
    from cosim.master.observers import LastValueObserver

    system = SystemSpec((InstanceSpec("a", str(stair), {"greeting": "g"}), InstanceSpec("b", str(stair))),
                        (Connection(VariableRef("a", "label"), VariableRef("b", "note")),), ())
    with Execution(system, 0.5, Jacobi(), record=[VariableRef("b", "heard")],
                   observers=[last := LastValueObserver()]) as execution:
        execution.step()
        assert execution.get("b.heard") == "g 0" and execution.get("a.counter") == 0.0
        execution.set("b.note", "pinned")
        execution.step()
        assert execution.get("b.heard") == "pinned"
        execution.release("b.note")
        execution.step()
        execution.step()
        assert execution.get("b.heard") == "g 1"
        assert execution.texts.text(last.values["b.heard"]) == "g 1"          # observers see the code
        with pytest.raises(Exception, match=r"b.note: variable is String; expected a text, found 3"):
            execution.set("b.note", 3)


@pytest.mark.slow             # a supervised run killed on purpose
def test_a_killed_worker_s_partial_results_keep_their_texts_and_units(stair, stage_fmu, tmp_path):
    """SIGKILL while the worker runs: the parent decodes the Strings from the worker's side file and reads the
    units from the modelDescriptions."""
    text = scenario_text(stair, f"    - {{name: stage, fmu: {stage_fmu}, parameters: {{max_internal_step: 0.5}}}}\n" + WIRED.replace(
        "record: [", "record: [stage.x.position, "), duration=100000).replace("coupling:", "step_timeout: 0\ncoupling:")
    path = tmp_path / "strings.yaml"
    path.write_text(text)
    process = warm_command.WarmCommand(["run", str(path), "--out", str(tmp_path / "out")])
    try:
        worker = _worker_of(process)
        time.sleep(1.5)
        os.kill(worker, signal.SIGKILL)
        _, stderr = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 3 and "was killed (SIGKILL, not by cosim: out of memory?)" in stderr, stderr
    table = pq.read_table(tmp_path / "out" / "timeseries.parquet")
    frame = table.to_pandas()
    assert len(frame) > 3
    assert list(frame["a.label"]) == [f"{GREETING} {int(t)}" for t in frame["time"]]
    assert list(frame["b.heard"].iloc[1:]) == list(frame["a.label"].iloc[:-1])
    assert table.schema.field("stage.x.position").metadata == {b"unit": b"rad"}
    assert table.schema.field("time").metadata == {b"unit": b"s"}
    csv = pd.read_csv(tmp_path / "out" / "timeseries.csv", keep_default_na=False)
    assert list(csv["a.label"]) == list(frame["a.label"])


def _worker_of(process: subprocess.Popen, timeout: float = 30) -> int:
    """The supervised worker: the run's child process, once it exists."""
    parent, deadline = process.pid, time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == parent:            # the field after the state: the parent's pid
                return int(stat.parent.name)
        time.sleep(0.05)
    raise AssertionError(f"no worker started: {process.communicate()}")


def export(stair: Path, tmp_path: Path) -> tuple[Path, Path]:
    """The two-stair system with its String connection and binding as an SSP package and an OSP folder."""
    from cosim.interop.export import write_osp, write_ssp

    system = SystemSpec((InstanceSpec("a", str(stair), {"greeting": GREETING}), InstanceSpec("b", str(stair))),
                        (Connection(VariableRef("a", "label"), VariableRef("b", "note")),), ())
    scenario = SimpleNamespace(name="strings", duration=3.0, step=0.5, path=tmp_path / "strings.yaml")
    return write_ssp(system, scenario, tmp_path / "strings.ssp"), write_osp(system, scenario, tmp_path / "osp")


def test_the_ssp_and_osp_export_carry_a_string_connection_and_binding(stair, tmp_path):
    from xml.etree import ElementTree as ET

    from fmpy.ssp.ssd import read_ssd

    ssp, osp_file = export(stair, tmp_path)          # the SSP validated against FMPy's SSP schema as it is written
    ssd = read_ssd(str(ssp))
    a = next(e for e in ssd.system.elements if e.name == "a")
    assert {c.name: c.kind for c in a.connectors}["label"] == "output"
    with zipfile.ZipFile(ssp) as package:
        document = ET.fromstring(package.read("SystemStructure.ssd"))
    ssd_ns = {"d": "http://ssp-standard.org/SSP1/SystemStructureDescription",
              "c": "http://ssp-standard.org/SSP1/SystemStructureCommon"}
    for component, connector in (("a", "label"), ("b", "note")):
        assert document.find(f".//d:Component[@name='{component}']/d:Connectors/d:Connector[@name='{connector}']"
                             f"/c:String", ssd_ns) is not None
    assert [(p.name, p.type, p.value) for p in a.parameterBindings[0].parameterValues[0].parameters] == [
        ("greeting", "String", GREETING)]
    assert [(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections] == [
        ("a", "label", "b", "note")]
    osp = ET.parse(osp_file)
    ns = {"o": "http://opensimulationplatform.com/MSMI/OSPSystemStructure"}
    assert osp.find(".//o:Simulator[@name='a']/o:InitialValues/o:InitialValue[@variable='greeting']/o:String",
                    ns).get("value") == GREETING
    assert [v.get("name") for v in osp.findall(".//o:VariableConnection/o:Variable", ns)] == ["label", "note"]


@pytest.mark.slow             # libcosim loads and runs both files
def test_libcosim_runs_the_exported_string_connection_as_this_master_does(stair, tmp_path):
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    ssp, osp = export(stair, tmp_path)
    log_output_level(CosimLogLevel.ERROR)
    seen = {}
    for name, execution in (("osp", CosimExecution.from_osp_config_file(osp_path=str(osp))),
                            ("ssp", CosimExecution.from_ssp_file(ssp_path=str(ssp), step_size=round(0.5e9)))):
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer=observer)
        assert execution.simulate_until(target_time=round(3e9))
        a, b = (execution.slave_index_from_instance_name(n) for n in "ab")
        refs = {v.name.decode(): v.reference for v in execution.slave_variables(a)}
        seen[name] = tuple(observer.last_string_values(slave, [refs[variable]])[0].decode("utf-8")
                           for slave, variable in ((a, "label"), (b, "heard")))
    # this master, Jacobi as libcosim's fixed-step algorithm: at 3 s a says "... 3" and b heard a's label at 2.5 s
    assert seen["osp"] == seen["ssp"] == (f"{GREETING} 3", f"{GREETING} 2")
