"""A scenario as a system of FMUs alone, and that system as SSP and OSP files for other tools.

``standalone_system`` replaces the master's sources by the trajectory
generator FMU: it is an instance like the others, connected to the
controllers' reference inputs and to the stage's disturbance inputs.  Then
the whole closed loop runs in a tool that knows nothing of scenario files.
Only what the generator covers can be exported (constant, sine and cosine,
step, and the circle contour), and only fixed, single-rate stepping.

``write_ssp`` writes an SSP 1.0 package: ``SystemStructure.ssd`` with
components, connectors, connections, parameter values (inline parameter
bindings) and the default experiment, and the FMUs under ``resources/``.
It is validated against the SSP schema FMPy ships before it is kept.
``write_osp`` writes ``OspSystemStructure.xml`` for libcosim beside copies of
the FMUs: base step, initial values and connections.
"""
from __future__ import annotations

import io
import shutil
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from cosim.atomic_files import umask, write_atomically
from cosim.errors import CosimError
from cosim.fmu_build import DEFAULT_FMU_DIR, fmu_path, write_entry
from cosim.master.parameters import check_parameters
from cosim.master.system_spec import Connection, InstanceSpec, SystemSpec, VariableRef
from cosim.models.signals import Constant, Signal, Sinusoid, Step
from cosim.scenario.settings import Scenario
from cosim.xy.xy_system import build_system

GENERATOR = "trajectory"
#: every component's parameter set has this name, so a tool applying one named set (Ecos) applies them all
PARAMETER_SET = "initial"
#: the generator's ``<channel>.kind`` codes (fmus/trajectory_slave.py)
CONSTANT, SINE, STEP = 0, 1, 2

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
#: OMSimulator's vendor annotation, from which alone it takes the root system's kind (other tools ignore it)
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
OSP = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"


def generator_parameters(signal: Signal, channel: str) -> dict[str, float | int]:
    """The generator's parameters that make ``channel`` produce ``signal``."""
    if isinstance(signal, Constant):
        return {f"{channel}.kind": CONSTANT, f"{channel}.value": signal.level}
    if isinstance(signal, Sinusoid):
        return {f"{channel}.kind": SINE, f"{channel}.amplitude": signal.amplitude,
                f"{channel}.angular_frequency": signal.angular_frequency, f"{channel}.phase": signal.phase,
                f"{channel}.offset": signal.offset}
    if isinstance(signal, Step):
        return {f"{channel}.kind": STEP, f"{channel}.time": signal.time, f"{channel}.before": signal.before,
                f"{channel}.value": signal.after}
    raise CosimError(f"{channel}: a {type(signal).__name__} signal has no counterpart in the trajectory "
                     f"generator FMU (it covers constant, sine/cosine/circle and step)")


#: source name pattern -> (generator channel, generator output)
def _generator_output(source_name: str) -> tuple[str, str]:
    kind, axis, *rest = source_name.split(".")
    if kind == "reference":
        return f"{axis}.reference", f"{axis}.{rest[0]}"
    if kind == "disturbance":
        return f"{axis}.disturbance", f"{axis}.T_L"
    raise CosimError(f"source {source_name!r} has no trajectory generator output")


def standalone_system(scenario: Scenario, fmu_dir: Path | None = None) -> SystemSpec:
    """The scenario's system with the trajectory generator FMU in place of the master's sources."""
    if scenario.own_system is not None:
        raise CosimError(f"{scenario.path}: export covers the built-in X-Y system; write an SSP or OSP file for "
                         f"your own system by hand for now")
    setup = scenario.xy
    if setup.stage_signals or setup.measurement_noise:
        raise CosimError(f"{scenario.path}: the trajectory generator covers references and disturbances only; "
                         f"time-varying stage parameters and measurement noise cannot be exported yet")
    if setup.instance_steps or scenario.step_control:
        raise CosimError(f"{scenario.path}: export covers fixed, single-rate stepping; remove instance_steps "
                         f"and step_control")
    fmu_dir = Path(fmu_dir or setup.fmu_dir or DEFAULT_FMU_DIR)
    base = build_system(scenario, fmu_dir)
    parameters: dict[str, float | int] = {}
    connections = list(base.connections)
    for source in base.sources:
        channel, output = _generator_output(source.name)
        parameters.update(generator_parameters(source.signal, channel))
        connections.append(Connection(VariableRef(GENERATOR, output), source.target))
    generator = InstanceSpec(GENERATOR, fmu_path("TrajectoryGenerator", fmu_dir), parameters)
    return SystemSpec((generator, *base.instances), tuple(connections), ())


def _typed_value(parent: ET.Element, namespace: str, variable, value) -> None:
    kind = "Integer" if variable.type in ("Integer", "Enumeration") else variable.type
    text = repr(float(value)) if kind == "Real" else str(value) if kind == "String" else str(int(value))
    ET.SubElement(parent, f"{{{namespace}}}{kind}", value=text)


def ssd_document(system: SystemSpec, scenario: Scenario, md: dict) -> ET.ElementTree:
    ET.register_namespace("ssd", SSD)
    ET.register_namespace("ssc", SSC)
    ET.register_namespace("ssv", SSV)
    ET.register_namespace("oms", OMS)
    root = ET.Element(f"{{{SSD}}}SystemStructureDescription", version="1.0", name=scenario.name)
    sys_el = ET.SubElement(root, f"{{{SSD}}}System", name=scenario.name)
    elements = ET.SubElement(sys_el, f"{{{SSD}}}Elements")
    for spec in system.instances:
        variables = {v.name: v for v in md[spec.name].modelVariables}
        component = ET.SubElement(elements, f"{{{SSD}}}Component", name=spec.name,
                                  source=f"resources/{Path(spec.fmu).name}", type="application/x-fmu-sharedlibrary")
        connectors = ET.SubElement(component, f"{{{SSD}}}Connectors")
        for v in md[spec.name].modelVariables:
            if v.causality in ("input", "output"):
                connector = ET.SubElement(connectors, f"{{{SSD}}}Connector", name=v.name, kind=v.causality)
                ET.SubElement(connector, f"{{{SSC}}}{'Integer' if v.type in ('Integer', 'Enumeration') else v.type}")
        if spec.parameters:
            bindings = ET.SubElement(component, f"{{{SSD}}}ParameterBindings")
            values = ET.SubElement(ET.SubElement(bindings, f"{{{SSD}}}ParameterBinding"), f"{{{SSD}}}ParameterValues")
            parameter_set = ET.SubElement(values, f"{{{SSV}}}ParameterSet", version="1.0", name=PARAMETER_SET)
            parameters = ET.SubElement(parameter_set, f"{{{SSV}}}Parameters")
            for name, value in spec.parameters.items():
                _typed_value(ET.SubElement(parameters, f"{{{SSV}}}Parameter", name=name), SSV, variables[name], value)
    connections = ET.SubElement(sys_el, f"{{{SSD}}}Connections")
    for c in system.connections:
        ET.SubElement(connections, f"{{{SSD}}}Connection", startElement=c.source.instance,
                      startConnector=c.source.variable, endElement=c.target.instance, endConnector=c.target.variable)
    _oms_master(sys_el, scenario.step)
    ET.SubElement(root, f"{{{SSD}}}DefaultExperiment", startTime="0.0", stopTime=repr(float(scenario.duration)))
    ET.indent(root)
    return ET.ElementTree(root)


def _oms_master(system: ET.Element, step: float) -> None:
    """OMSimulator's annotation of the root system: a fixed-step master at ``step`` (without it OMSimulator refuses
    the file, "[NewSystem] internal error"; the SSP schema lets any tool annotate)."""
    annotation = ET.SubElement(ET.SubElement(system, f"{{{SSD}}}Annotations"), f"{{{SSC}}}Annotation",
                               type="org.openmodelica")
    information = ET.SubElement(ET.SubElement(annotation, f"{{{OMS}}}Annotations"),
                                f"{{{OMS}}}SimulationInformation")
    ET.SubElement(information, f"{{{OMS}}}FixedStepMaster", description="oms-ma", stepSize=repr(float(step)))


def write_ssp(system: SystemSpec, scenario: Scenario, path: Path) -> Path:
    """The SSP package, validated against FMPy's SSP schema before it replaces ``path``."""
    from fmpy.ssp.ssd import read_ssd

    md = check_parameters(system)
    document = ssd_document(system, scenario, md)

    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w") as z:
            ssd = io.BytesIO()
            document.write(ssd, encoding="utf-8", xml_declaration=True)
            write_entry(z, "SystemStructure.ssd", ssd.getvalue())
            for fmu in sorted({Path(s.fmu) for s in system.instances}):
                write_entry(z, f"resources/{fmu.name}", fmu.read_bytes())
        try:
            read_ssd(str(tmp), validate=True)
        except Exception as exc:  # fmpy raises a plain Exception with the schema's messages
            raise CosimError(f"the SSP written for {scenario.path} does not validate: {exc}") from None

    return write_atomically(Path(path), write)


def osp_document(system: SystemSpec, scenario: Scenario, md: dict) -> ET.ElementTree:
    ET.register_namespace("", OSP)
    root = ET.Element(f"{{{OSP}}}OspSystemStructure", version="0.1")
    ET.SubElement(root, f"{{{OSP}}}StartTime").text = "0.0"
    ET.SubElement(root, f"{{{OSP}}}BaseStepSize").text = repr(float(scenario.step))
    ET.SubElement(root, f"{{{OSP}}}Algorithm").text = "fixedStep"
    simulators = ET.SubElement(root, f"{{{OSP}}}Simulators")
    for spec in system.instances:
        variables = {v.name: v for v in md[spec.name].modelVariables}
        simulator = ET.SubElement(simulators, f"{{{OSP}}}Simulator", name=spec.name, source=Path(spec.fmu).name)
        if spec.parameters:
            initial = ET.SubElement(simulator, f"{{{OSP}}}InitialValues")
            for name, value in spec.parameters.items():
                _typed_value(ET.SubElement(initial, f"{{{OSP}}}InitialValue", variable=name), OSP,
                             variables[name], value)
    connections = ET.SubElement(root, f"{{{OSP}}}Connections")
    for c in system.connections:
        connection = ET.SubElement(connections, f"{{{OSP}}}VariableConnection")
        ET.SubElement(connection, f"{{{OSP}}}Variable", simulator=c.source.instance, name=c.source.variable)
        ET.SubElement(connection, f"{{{OSP}}}Variable", simulator=c.target.instance, name=c.target.variable)
    ET.indent(root)
    return ET.ElementTree(root)


def write_osp(system: SystemSpec, scenario: Scenario, out_dir: Path) -> Path:
    """``OspSystemStructure.xml`` and the FMUs in ``out_dir`` (built in a temporary folder, then moved)."""
    md = check_parameters(system)
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        for fmu in {Path(s.fmu) for s in system.instances}:
            shutil.copy2(fmu, staging / fmu.name)
        osp_document(system, scenario, md).write(staging / "OspSystemStructure.xml", encoding="utf-8",
                                                 xml_declaration=True)
        if out_dir.exists():
            shutil.rmtree(out_dir)
        staging.chmod(0o777 & ~umask())       # mkdtemp makes it 0700
        staging.rename(out_dir)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out_dir / "OspSystemStructure.xml"
