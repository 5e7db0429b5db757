"""Builds the C host of this folder (``jacobi_host.c``) and writes what it runs: a system of the master's.

The system file is written from the master's own ``SystemSpec`` (``build_system``): the same instances,
parameters, connections and sources as ``cosim run``.  The sources' values at every step start come from
the project's signal objects, so the C host computes only the FMI calls and the exchange.
"""
from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

from cosim.master.fmi.archive import binary_member, read_description
from cosim.master.system_spec import SystemSpec, VariableRef

HERE = Path(__file__).resolve().parent


def build_host(dest: Path, compiler: str) -> Path:
    """``jacobi_host`` in ``dest``, compiled against fmpy's FMI 2.0 headers."""
    import fmpy

    exe = Path(dest) / "jacobi_host"
    subprocess.run([compiler, "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-O1", "-Wall", "-Werror",
                    "-I", str(Path(fmpy.__file__).parent / "c-code"), str(HERE / "jacobi_host.c"), "-ldl",
                    "-o", str(exe)], check=True, capture_output=True, text=True)
    return exe


def _value_line(variable, value) -> str:
    kind = variable.type
    if kind == "Real":
        return f"real {variable.valueReference} {float(value).hex()}"
    if kind in ("Integer", "Enumeration"):
        return f"integer {variable.valueReference} {int(value)}"
    if kind == "Boolean":
        return f"boolean {variable.valueReference} {int(bool(value))}"
    return f"string {variable.valueReference} {value}"


def write_system(system: SystemSpec, step: float, duration: float, record: list[VariableRef],
                 dest: Path) -> tuple[Path, Path]:
    """The system file and the sources file for a Jacobi run of ``duration`` at ``step`` from t = 0.

    Only what the C host implements is accepted: zero-order hold, no perturbation, one step for all."""
    dest = Path(dest)
    steps = round(duration / step)
    assert all(c.approximation == 0 and c.perturbation is None for c in system.connections)
    assert all(spec.step is None for spec in system.instances)
    names = [spec.name for spec in system.instances]
    outputs: dict[str, list[str]] = {name: [] for name in names}
    for c in system.connections:                    # the master's output order: first appearance
        if c.source.variable not in outputs[c.source.instance]:
            outputs[c.source.instance].append(c.source.variable)
    lines = [f"start {0.0.hex()}", f"step {step.hex()}", f"stop {float(duration).hex()}", f"steps {steps}",
             f"sources {len(system.sources)}"]
    folders: dict[Path, Path] = {}
    for spec in system.instances:
        md = read_description(spec.fmu)
        variables = {v.name: v for v in md.modelVariables}
        fmu = Path(spec.fmu).resolve()
        if fmu not in folders:                      # one extraction per FMU file, as the master's loader
            folders[fmu] = dest / f"fmu{len(folders)}"
            with zipfile.ZipFile(fmu) as archive:
                archive.extractall(folders[fmu])
        folder = folders[fmu]
        lines += [f"instance {spec.name}", f"guid {md.guid}", f"directory {folder}",
                  f"binary {folder / binary_member(md)}"]
        lines += [_value_line(variables[name], value) for name, value in spec.parameters.items()]
        lines += [f"output {variables[name].valueReference}" for name in outputs[spec.name]]
        for c in system.connections:               # the master's input order: connections, then sources
            if c.target.instance == spec.name:
                producer = c.source.instance
                lines.append(f"input {variables[c.target.variable].valueReference} connection "
                             f"{names.index(producer)} {outputs[producer].index(c.source.variable)}")
        for k, s in enumerate(system.sources):
            if s.target.instance == spec.name:
                lines.append(f"input {variables[s.target.variable].valueReference} source {k}")
    for ref in record:
        lines.append(f"record {names.index(ref.instance)} {outputs[ref.instance].index(ref.variable)}")
    system_file, sources_file = dest / "system.txt", dest / "sources.txt"
    system_file.write_text("\n".join(lines) + "\n")
    sources_file.write_text("".join(" ".join(s.value(n * step).hex() for s in system.sources) + "\n"
                                    for n in range(steps)))
    return system_file, sources_file


def read_points(path: Path) -> list[tuple[float, ...]]:
    """The host's output: the time and the recorded outputs at every communication point."""
    return [tuple(float.fromhex(word) for word in line.split()) for line in Path(path).read_text().splitlines()]
