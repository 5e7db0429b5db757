"""The exported system in other masters, compared with this project's master on the same system.

Like is compared with like: each tool runs the standalone system (the
trajectory generator FMU, the stage, both controllers) at the scenario's
step under Jacobi semantics, and so does our master.  What differs between
the tools is stated and corrected, not hidden:

* libcosim (``libcosimpy``, the OSP file and, as a row of its own, the SSP
  file): its fixed-step algorithm is Jacobi and starts from the initial
  outputs, as ours does.  Its time series come in integer nanoseconds.
  (libcosimpy 0.0.6 trims a sample from any request that includes step 0, so
  samples are read from step 1.)  Its SSP loader sets only parameters and
  inputs, which is why start values are parameters (``theta_start[i]``).
* Ecos (``ecospy``, the SSP file): it applies one named parameter set at
  initialization, so every component's set is named ``initial``.  Its library
  needs ``libtbb.so.12`` from the ``tbb`` wheel, loaded by path first.
* FMPy ``simulate_ssp`` (the SSP file): it does not apply the SSD's parameter
  bindings (they are read back from the file with FMPy's reader and passed as
  its ``parameter_set``); it starts every input at 0.0 instead of the
  initial outputs; and it records the outputs after each step under the
  step's start time.  The time stamps are corrected by one step.  Our master
  is run a second time with every input pinned to 0 for the first step, and
  FMPy is compared with that run.

The closed loop bursts (see ``compare.py``): past about 8.4 s on
``paper_circle`` it amplifies round-off by orders of magnitude, so tools that
agree to 1e-15 before part by 1e-2 after.  ``agrees_until`` says up to when
the positions agree within ``AGREEMENT``.

libcosim and Ecos unpack what they load into folders of the temp dir
(``libcosim_*``, ``ecos_ssp_*``) and Ecos never removes its own; both take
the temp dir from ``TMPDIR``, FMPy and our loader from ``tempfile``.  So the
tools run with the temp dir set to a folder of ours, removed afterwards
whatever happens.
"""
from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import pandas as pd

from cosim.errors import CosimError, close_matches
from cosim.master.algorithms.fixed_step import Jacobi
from cosim.master.execution import Execution
from cosim.master.observers import RecordingObserver
from cosim.master.system_spec import SystemSpec
from cosim.scenario.settings import Scenario
from cosim.xy.names import POSITIONS

#: "agrees": positions within this [rad]; ``agrees_until`` is the last common time point before they part
AGREEMENT = 1e-9
TOOLS = ("libcosim", "libcosim-ssp", "fmpy-ssp", "ecos")


@dataclass
class ToolRun:
    tool: str
    frame: pd.DataFrame            # time and POSITIONS
    wall_time: float
    note: str


def run_master(system: SystemSpec, scenario: Scenario, zero_first_inputs: bool = False) -> ToolRun:
    recorder = RecordingObserver(initial_rows=round(scenario.duration / scenario.step) + 2)
    started = time.perf_counter()
    with Execution(system, scenario.step, Jacobi(), stop_time=scenario.duration, observers=[recorder]) as ex:
        if zero_first_inputs:
            inputs = [str(c.target) for c in system.connections]
            for name in inputs:
                ex.set(name, 0.0)
            ex.step()
            for name in inputs:
                ex.release(name)
        ex.run_until(scenario.duration)
    frame = recorder.to_dataframe()[["time", *POSITIONS]]
    note = "every input 0.0 for the first step (as FMPy)" if zero_first_inputs else "Jacobi, from the initial outputs"
    return ToolRun("cosim" + (" (FMPy start)" if zero_first_inputs else ""), frame, time.perf_counter() - started, note)


def run_libcosim(system_file: Path, scenario: Scenario) -> ToolRun:
    """libcosim on the OSP folder, or on the SSP package if ``system_file`` is a file."""
    try:
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError:
        raise CosimError("libcosim is not installed: pip install libcosimpy (make test installs it)") from None
    log_output_level(CosimLogLevel.ERROR)
    steps = round(scenario.duration / scenario.step)
    started = time.perf_counter()
    ssp = Path(system_file).is_file()
    try:
        if ssp:
            execution = CosimExecution.from_ssp_file(ssp_path=str(system_file), step_size=round(scenario.step * 1e9))
        else:
            execution = CosimExecution.from_osp_config_file(osp_path=str(system_file))
    except Exception as exc:  # libcosimpy raises plain exceptions; the reason is in libcosim's log
        raise CosimError(f"libcosim could not load {system_file}: {exc}") from None
    observer = CosimObserver.create_time_series(buffer_size=steps + 10)
    execution.add_observer(observer=observer)
    stage = execution.slave_index_from_instance_name("stage")
    references = {v.name.decode(): v.reference for v in execution.slave_variables(stage)}
    for name in POSITIONS:
        observer.start_time_series(stage, references[name.split(".", 1)[1]], CosimVariableType.REAL)
    if not execution.simulate_until(target_time=round(scenario.duration * 1e9)):
        raise CosimError(f"libcosim failed to simulate {system_file}: {execution.status()}")
    columns = {}
    for name in POSITIONS:
        times, _, values = observer.time_series_real_samples(stage, references[name.split(".", 1)[1]],
                                                             from_step=1, sample_count=steps)
        columns["time"] = np.array(times) * 1e-9
        columns[name] = np.array(values)
    wall = time.perf_counter() - started
    if ssp:
        return ToolRun("libcosim-ssp", pd.DataFrame(columns), wall, "SSP file; times from nanoseconds")
    return ToolRun("libcosim", pd.DataFrame(columns), wall, "OSP file; times from nanoseconds")


def load_tbb() -> None:
    """ecospy's library needs libtbb.so.12, which the tbb wheel puts in <prefix>/lib, off the loader's path."""
    import ctypes
    import glob
    import sys

    for path in sorted(glob.glob(f"{sys.prefix}/lib/libtbb.so.12*")):
        ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
        return


def run_ecos(ssp: Path, scenario: Scenario) -> ToolRun:
    from cosim.interop.export import PARAMETER_SET

    try:
        load_tbb()
        from ecospy import EcosSimulation
    except (ImportError, OSError) as exc:
        raise CosimError(f"Ecos is not available: pip install ecospy tbb (make test installs them): {exc}") from None
    steps = round(scenario.duration / scenario.step)
    started = time.perf_counter()
    try:
        simulation = EcosSimulation(step_size=scenario.step, ssp_path=str(ssp))
    except Exception as exc:  # ecospy raises plain exceptions
        raise CosimError(f"Ecos could not load {ssp}: {exc}") from None
    if not simulation.init(0.0, PARAMETER_SET):
        raise CosimError(f"Ecos could not initialize {ssp} with parameter set {PARAMETER_SET!r}")
    rows = np.empty((steps, 1 + len(POSITIONS)))
    names = [f"stage::{name.split('.', 1)[1]}" for name in POSITIONS]
    for k in range(steps):
        rows[k, 0] = simulation.step(1)
        rows[k, 1:] = [simulation.get_real(name) for name in names]
    wall = time.perf_counter() - started
    return ToolRun("ecos", pd.DataFrame(rows, columns=["time", *POSITIONS]), wall,
                   f"SSP file; parameter set {PARAMETER_SET!r} applied at init")


def fmpy_parameter_set(ssp: Path):
    """The SSD's inline parameter bindings, read with FMPy, as the parameter_set simulate_ssp applies."""
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    ssd = read_ssd(str(ssp), validate=True)
    parameter_set = ParameterSet(name="bindings")
    for component in ssd.system.elements:
        for binding in component.parameterBindings:
            for values in binding.parameterValues:
                for p in values.parameters:
                    parameter_set.parameters.append(
                        Parameter(name=f"{component.name}.{p.name}", type=p.type, value=p.value))
    return parameter_set


def run_fmpy_ssp(ssp: Path, scenario: Scenario) -> ToolRun:
    from fmpy.ssp.simulation import simulate_ssp

    started = time.perf_counter()
    result = simulate_ssp(str(ssp), stop_time=scenario.duration, step_size=scenario.step,
                          parameter_set=fmpy_parameter_set(ssp))
    wall = time.perf_counter() - started
    steps = round(scenario.duration / scenario.step)
    frame = pd.DataFrame({"time": result["time"][:steps] + scenario.step,
                          **{name: result[name][:steps] for name in POSITIONS}})
    return ToolRun("fmpy-ssp", frame, wall, "SSP file; time stamps moved one step on, parameters passed in")


def agreement(run: ToolRun, reference: ToolRun, step: float) -> dict:
    """Max-abs difference at the time points both have (matched as whole steps)."""
    a = run.frame.assign(k=np.round(run.frame["time"] / step).astype(np.int64))
    b = reference.frame.assign(k=np.round(reference.frame["time"] / step).astype(np.int64))
    both = a.merge(b, on="k", suffixes=("", "_ref"))
    if both.empty:
        raise CosimError(f"{run.tool} and {reference.tool} have no time point in common")
    spread = np.max([np.abs(both[name] - both[f"{name}_ref"]).to_numpy() for name in POSITIONS], axis=0)
    beyond = np.flatnonzero(spread > AGREEMENT)
    if beyond.size == 0:
        until = both["time_ref"].iloc[-1]
    else:                                    # NaN: they differ from the first common point on
        until = both["time_ref"].iloc[beyond[0] - 1] if beyond[0] > 0 else float("nan")
    return {"tool": run.tool, "against": reference.tool, "points": len(both),
            "time_offset": float(np.max(np.abs(both["time"] - both["time_ref"]))),
            "agrees_until": float(until),
            **{f"max_abs[{name}]": float(np.max(np.abs(both[name] - both[f"{name}_ref"]))) for name in POSITIONS},
            "wall_time_s": run.wall_time, "note": run.note}


@contextlib.contextmanager
def private_temp_dir() -> Iterator[Path]:
    """For the duration, the process's temp dir (``TMPDIR`` and ``tempfile``'s) is a new folder; then it is removed."""
    folder = tempfile.mkdtemp(prefix="cosim_crosscheck_")
    saved_environ, saved_tempdir = os.environ.get("TMPDIR"), tempfile.tempdir
    os.environ["TMPDIR"] = tempfile.tempdir = folder
    try:
        yield Path(folder)
    finally:
        if saved_environ is None:
            os.environ.pop("TMPDIR", None)
        else:
            os.environ["TMPDIR"] = saved_environ
        tempfile.tempdir = saved_tempdir
        shutil.rmtree(folder, ignore_errors=True)


def crosscheck(system: SystemSpec, scenario: Scenario, ssp: Path, osp_dir: Path, tools=TOOLS,
               log: Callable[[str], None] = lambda _: None) -> pd.DataFrame:
    """Every tool's run against ours, one row each; the tools' temporary folders are removed afterwards."""
    unknown = [t for t in tools if t not in TOOLS]
    if unknown:
        raise CosimError(f"unknown tool(s) {', '.join(unknown)}; expected some of {', '.join(TOOLS)}"
                         + "".join(close_matches(t, TOOLS) for t in unknown))
    with private_temp_dir():
        return _run_tools(system, scenario, ssp, osp_dir, tools, log)


def _run_tools(system: SystemSpec, scenario: Scenario, ssp: Path, osp_dir: Path, tools,
               log: Callable[[str], None]) -> pd.DataFrame:
    log("cosim (this master) ...")
    ours = run_master(system, scenario)
    rows = [agreement(ours, ours, scenario.step)]
    if "libcosim" in tools:
        log("libcosim ...")
        rows.append(agreement(run_libcosim(osp_dir, scenario), ours, scenario.step))
    if "libcosim-ssp" in tools:
        log("libcosim (SSP) ...")
        rows.append(agreement(run_libcosim(ssp, scenario), ours, scenario.step))
    if "ecos" in tools:
        log("Ecos ...")
        rows.append(agreement(run_ecos(ssp, scenario), ours, scenario.step))
    if "fmpy-ssp" in tools:
        log("cosim with FMPy's start, and FMPy simulate_ssp ...")
        ours_zero = run_master(system, scenario, zero_first_inputs=True)
        rows.append(agreement(ours_zero, ours, scenario.step))
        rows.append(agreement(run_fmpy_ssp(ssp, scenario), ours_zero, scenario.step))
    return pd.DataFrame(rows)


def crosscheck_into(scenario: Scenario, fmu_dir: Path | None, tools, out: Path,
                    log: Callable[[str], None] = lambda _: None) -> tuple[pd.DataFrame, list[Path]]:
    """``cosim crosscheck``: the scenario's standalone system exported into ``out`` (SSP and OSP), run in every tool
    and in this master, and the agreement written; the table and the files written."""
    from cosim.atomic_files import write_csv
    from cosim.interop.export import standalone_system, write_osp, write_ssp

    system = standalone_system(scenario, fmu_dir)
    ssp = write_ssp(system, scenario, out / f"{scenario.name}.ssp")
    osp = write_osp(system, scenario, out / "osp").parent
    table = crosscheck(system, scenario, ssp, osp, tools, log)
    return table, [ssp, osp, write_csv(out / "agreement.csv", table)]


def format_agreement(table: pd.DataFrame) -> str:
    lines = [f"{'tool':20} {'against':20} {'points':>7} {'max|dx|':>10} {'max|dy|':>10} "
             f"{'within 1e-9 until':>17} {'wall s':>7}  how"]
    for _, r in table.iterrows():
        lines.append(f"{r['tool']:20} {r['against']:20} {r['points']:7d} {r['max_abs[stage.x.position]']:10.2e} "
                     f"{r['max_abs[stage.y.position]']:10.2e} "
                     f"{'never' if math.isnan(r['agrees_until']) else format(r['agrees_until'], '.4g') + ' s':>17} "
                     f"{r['wall_time_s']:7.2f}  "
                     f"{r['note']}")
    return "\n".join(lines)
