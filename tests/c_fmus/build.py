"""Builds the C test FMUs of this folder with the system's C compiler (the tests skip without one)."""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

STAIR_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Stair" guid="{{5a0e6b52-7d5e-4c1a-9a53-{guid}}}"
    generationTool="cosim tests/c_fmus" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Stair" canHandleVariableCommunicationStepSize="{variable}"
      canGetAndSetFMUstate="false" canSerializeFMUstate="false" canBeInstantiatedOnlyOncePerProcess="{once}"/>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.5"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="counter" valueReference="1" causality="output" variability="discrete"><Integer/></ScalarVariable>
    <ScalarVariable name="ended" valueReference="2" causality="output" variability="discrete"><Boolean/></ScalarVariable>
    <ScalarVariable name="end_time" valueReference="3" causality="parameter" variability="fixed" initial="exact"><Real start="1e300"/></ScalarVariable>
    <ScalarVariable name="terminate" valueReference="4" causality="parameter" variability="fixed" initial="exact"><Boolean start="true"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="5" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="integral" valueReference="6" causality="output" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="level" valueReference="7" causality="input" variability="discrete"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="enable" valueReference="8" causality="input" variability="discrete"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="twice_level" valueReference="9" causality="output" variability="discrete"><Integer/></ScalarVariable>
    <ScalarVariable name="enabled" valueReference="10" causality="output" variability="discrete"><Boolean/></ScalarVariable>
    <ScalarVariable name="greeting" valueReference="11" causality="parameter" variability="fixed" initial="exact"><String start="stair"/></ScalarVariable>
    <ScalarVariable name="label" valueReference="12" causality="output" variability="discrete"><String/></ScalarVariable>
    <ScalarVariable name="note" valueReference="13" causality="input" variability="discrete"><String start=""/></ScalarVariable>
    <ScalarVariable name="heard" valueReference="14" causality="output" variability="discrete"><String/></ScalarVariable>
    <ScalarVariable name="accumulate" valueReference="15" causality="parameter" variability="fixed" initial="exact"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="stop_inside" valueReference="16" causality="parameter" variability="fixed" initial="exact"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="lag" valueReference="17" causality="output" variability="continuous"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{unknowns}    </Outputs>
    <InitialUnknowns>
{unknowns}    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


#: the outputs' indices in ModelVariables (1-based): x, counter, ended, integral, twice_level, enabled, label,
#: heard, lag; all states
OUTPUTS = (1, 2, 3, 7, 10, 11, 13, 15, 18)
UNKNOWNS = "".join(f'      <Unknown index="{k}" dependencies=""/>\n' for k in OUTPUTS)


def compiler() -> str | None:
    return shutil.which("cc") or shutil.which("gcc")


def build_stair(dest: Path, variable_step: bool = True, once_per_process: bool = False, name: str | None = None,
                edit: tuple[str, str] | None = None) -> Path:
    """``Stair.fmu`` in ``dest``; ``variable_step=False``: ``StairFixedStep.fmu``, which declares
    canHandleVariableCommunicationStepSize false (and refuses a step of another length);
    ``once_per_process``: ``StairOnce.fmu``, which declares canBeInstantiatedOnlyOncePerProcess; ``name`` and
    ``edit`` (old, new): ``<name>.fmu``, whose modelDescription has ``old`` replaced by ``new`` (it must occur)."""
    import fmpy

    dest = Path(dest)
    name = name or ("StairOnce" if once_per_process else "Stair" if variable_step else "StairFixedStep")
    build = dest / name
    (build / "binaries" / "linux64").mkdir(parents=True, exist_ok=True)
    subprocess.run([compiler(), "-shared", "-fPIC", "-O1", f"-DSTRICT_STEP={0 if variable_step else 1}",
                    "-I", str(Path(fmpy.__file__).parent / "c-code"), str(HERE / "stair.c"), "-lm",
                    "-o", str(build / "binaries" / "linux64" / "Stair.so")], check=True, capture_output=True)
    xml = STAIR_XML.format(variable="true" if variable_step else "false", once="true" if once_per_process else "false",
                           unknowns=UNKNOWNS, guid=f"{sum(map(ord, name)):012d}")
    if edit is not None:
        assert edit[0] in xml, edit[0]
        xml = xml.replace(*edit)
    (build / "modelDescription.xml").write_text(xml)
    fmu = dest / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(build.rglob("*")):
            if path.is_file():
                archive.write(path, path.relative_to(build).as_posix())
    return fmu
