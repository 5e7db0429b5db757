"""Where a macro step goes: our master against the floor of the FMI path, the slaves' own Python and libcosim.

Issue 12 (part 1) measures, in one process pinned to one core (it re-executes
itself under ``taskset -c CORE``), on ``paper_circle`` at its step (2e-4 s):

- per macro step, in interleaved rounds (master, ctypes loop, slaves at the
  short duration, then the three at the long one), each figure the slope
  between the two durations so that set-up cancels:
  * our master through the Python API (``simulate``, Gauss-Seidel, a recorder);
  * the floor of the FMI path: the same three built FMUs (stage, controller_x,
    controller_y), their libraries loaded with ``ctypes.CDLL`` and called
    directly, Gauss-Seidel in the master's order, the sources precomputed;
  * the slaves' own Python (the classes of ``fmus/``, staged as ``cosim
    build-fmus`` stages them), called directly with no FMI;
  * the share of a step spent inside the master's FMI calls (``CallStatistics``);
- libcosim on the exported system (generator, stage, two controllers) against
  our master on the same system under Jacobi, libcosim's fixed-step algorithm,
  in interleaved pairs of whole runs;
- the monolithic run's wall time;
- ``cosim run`` as a command: a 1-step run and the whole 10 s run, each beside
  the same command with timestamps (start-up, FMU set-up, steps, writing and
  plots), and ``python -X importtime`` of the 1-step run; the whole run against
  the ``cosim run`` of ``--baseline`` (default 22a4049, before issue 12's work:
  its ``cosim/`` and ``fmus/`` staged with ``git archive``, run from that tree
  with the FMUs its own ``build-fmus`` built), in interleaved pairs (baseline,
  ours, then ours timestamped);
- a cProfile of a ``simulate`` (``--profile N``: the top N functions by own time).

Comparisons are medians of the paired differences or ratios.  The figures are
printed beside the issue's targets (master above the ctypes loop at most 5 us
per instance per macro step, 15 us for the paper loop; at most 0.5x libcosim's
wall time; the whole ``cosim run`` at most 0.4x the baseline's, its start-up at
most 0.7 s, writing and plots at most 0.5 s) and written to ``OUT/floor.json``.

    .venv/bin/python bench/floor.py [--scenario FILE] [--durations S S] [--rounds N] [--out DIR] ...
"""
from __future__ import annotations

import argparse
import contextlib
import cProfile
import ctypes
import dataclasses
import importlib
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import Callable, Iterator, Sequence

from common import BASELINE, add_pin_arguments, extract, machine, paired, pin_as_asked, quartiles
from fmpy import calloc, free, read_model_description
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from pythonfmu import Real

from cosim.atomic_files import write_json
from cosim.fmu_build import FMU_SOURCES, stage_slave
from cosim.interop.crosscheck import agreement, private_temp_dir, run_libcosim, run_master
from cosim.interop.export import standalone_system, write_osp
from cosim.master.fmi import pythonfmu_exit
from cosim.master.fmi.archive import binary_member
from cosim.master.system_spec import SystemSpec
from cosim.runs.cosimulation import simulate
from cosim.runs.monolithic_run import simulate_monolithic
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import Scenario, with_overrides
from cosim.xy.names import POSITIONS, STAGE, controller_name, disturbance, reference, reference_velocity
from cosim.xy.xy_system import build_system

#: master above the ctypes loop, per instance and macro step [us]
PER_INSTANCE_TARGET_US = 5.0
TARGETS = {"master_above_loop_us": 3 * PER_INSTANCE_TARGET_US, "ours_over_libcosim": 0.5,
           "cosim_run_over_baseline": 0.4, "startup_s": 0.7, "writing_and_plots_s": 0.5}
#: the loops' stage positions agree with the master's within this [rad]
AGREEMENT = 1e-9
US = 1e6


@dataclass(frozen=True)
class Settings:
    """How much the bench measures (the defaults keep it under about 5 minutes here)."""

    durations: tuple[float, float] = (0.4, 2.0)
    rounds: int = 10
    libcosim_duration: float = 2.0
    libcosim_pairs: int = 8
    monolithic_duration: float = 2.0
    monolithic_runs: int = 5
    startup_pairs: int = 5
    #: pairs of the scenario's whole `cosim run` and the baseline's (0: none)
    whole_pairs: int = 3
    #: the whole run's duration (None: the scenario's)
    whole_duration: float | None = None
    #: the commit whose `cosim run` the whole run is compared with
    baseline: str = BASELINE
    profile_duration: float = 2.0
    #: the top functions of the profile (0: no profile)
    profile_top: int = 15
    warm_up: bool = True


def source_values(system: SystemSpec, step: float, steps: int) -> dict[str, list[float]]:
    """Every source's value at each step's start ``k * step``, k = 0 .. steps, as the master evaluates it."""
    return {s.name: [s.value(k * step) for k in range(steps + 1)] for s in system.sources}


def _fail(what: str, messages: Sequence[str]) -> SystemExit:
    """The bench stops: an FMI call of ``what`` returned a status other than fmi2OK (the FMU's last words)."""
    said = "".join(f"\n  {m}" for m in messages[-3:])
    return SystemExit(f"error: {what}: an FMI call did not return fmi2OK{said}")


# -- the floor of the FMI path: the built FMUs through ctypes alone ----------------------------
def _bind(lib: ctypes.CDLL) -> None:
    """The FMI 2.0 functions the loop calls, with their C signatures (fmi2Functions.h)."""
    c_int, c_uint_p, c_double_p, c_void_p = ctypes.c_int, ctypes.POINTER(ctypes.c_uint), \
        ctypes.POINTER(ctypes.c_double), ctypes.c_void_p
    signatures = {
        "fmi2Instantiate": ([ctypes.c_char_p, c_int, ctypes.c_char_p, ctypes.c_char_p,
                             ctypes.POINTER(fmi2CallbackFunctions), c_int, c_int], c_void_p),
        "fmi2SetupExperiment": ([c_void_p, c_int, ctypes.c_double, ctypes.c_double, c_int, ctypes.c_double], c_int),
        "fmi2EnterInitializationMode": ([c_void_p], c_int),
        "fmi2ExitInitializationMode": ([c_void_p], c_int),
        "fmi2Terminate": ([c_void_p], c_int),
        "fmi2FreeInstance": ([c_void_p], None),
        "fmi2SetReal": ([c_void_p, c_uint_p, ctypes.c_size_t, c_double_p], c_int),
        "fmi2GetReal": ([c_void_p, c_uint_p, ctypes.c_size_t, c_double_p], c_int),
        "fmi2SetInteger": ([c_void_p, c_uint_p, ctypes.c_size_t, ctypes.POINTER(c_int)], c_int),
        "fmi2DoStep": ([c_void_p, ctypes.c_double, ctypes.c_double, c_int], c_int),
    }
    for name, (argtypes, restype) in signatures.items():
        function = getattr(lib, name)
        function.argtypes, function.restype = argtypes, restype


@dataclass
class _Library:
    lib: ctypes.CDLL
    description: object          # fmpy's ModelDescription
    resources: bytes             # the file URI of the extracted resources folder

    def references(self, names: Sequence[str]) -> ctypes.Array:
        variables = {v.name: v.valueReference for v in self.description.modelVariables}
        return (ctypes.c_uint * len(names))(*(variables[n] for n in names))


class FmiLoop:
    """The paper loop's built FMUs, each extracted once into ``workdir`` and its library loaded with ctypes.CDLL;
    ``run`` instantiates, initializes and steps them as the master does, with no other code between the calls."""

    def __init__(self, system: SystemSpec, workdir: Path) -> None:
        self.system = system
        self.messages: list[str] = []
        self._libraries: dict[Path, _Library] = {}
        pythonfmu_exit.install()                    # the libraries are pythonfmu's: their exit needs the hook
        for spec in system.instances:
            path = Path(spec.fmu).resolve()
            if path in self._libraries:
                continue
            md = read_model_description(str(path))
            folder = workdir / path.stem
            with zipfile.ZipFile(path) as archive:
                archive.extractall(folder)
            lib = ctypes.CDLL(str(folder / binary_member(md)))
            _bind(lib)
            self._libraries[path] = _Library(lib, md, (folder / "resources").as_uri().encode())

        def logger(environment, instance, status, category, message) -> None:
            self.messages.append(f"[{status}] {(instance or b'').decode()}: {(message or b'').decode()}")

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)

    def _library(self, name: str) -> _Library:
        spec = next(s for s in self.system.instances if s.name == name)
        return self._libraries[Path(spec.fmu).resolve()]

    def _open(self, name: str, duration: float) -> int:
        """Instantiate ``name``, set its parameters as the master does, set up, enter initialization mode."""
        library = self._library(name)
        lib, md = library.lib, library.description
        spec = next(s for s in self.system.instances if s.name == name)
        component = lib.fmi2Instantiate(name.encode(), 1, md.guid.encode(), library.resources,
                                        ctypes.byref(self._callbacks), 0, 1)
        if not component:
            raise SystemExit(f"error: the ctypes loop: fmi2Instantiate of {name} failed: {self.messages[-3:]}")
        types = {v.name: v.type for v in md.modelVariables}
        for parameter, value in spec.parameters.items():
            vr = library.references([parameter])
            status = (lib.fmi2SetReal(component, vr, 1, (ctypes.c_double * 1)(value)) if types[parameter] == "Real"
                      else lib.fmi2SetInteger(component, vr, 1, (ctypes.c_int * 1)(int(value))))
            if status:
                raise _fail(f"the ctypes loop: {name} fmi2Set {parameter}", self.messages)
        if lib.fmi2SetupExperiment(component, 0, 0.0, 0.0, 1, duration) or lib.fmi2EnterInitializationMode(component):
            raise _fail(f"the ctypes loop: {name} set-up", self.messages)
        return component

    def run(self, duration: float, step: float, sources: dict[str, list[float]],
            record: list[tuple[float, float, float]] | None = None) -> tuple[float, float]:
        """Step the loop to ``duration`` (Gauss-Seidel: stage, controller_x, controller_y); the stage's positions
        at the end, and with ``record`` the time and both positions after every step appended to it."""
        steps = round(duration / step)
        ctrl_x, ctrl_y = controller_name("x"), controller_name("y")
        stage_lib, ctrl_lib = self._library(STAGE), self._library(ctrl_x)
        if self._library(ctrl_y) is not ctrl_lib:
            raise SystemExit("error: the ctypes loop expects both controllers from one FMU")
        stage_in_vr = stage_lib.references(["x.i_q", "y.i_q", "x.T_L", "y.T_L"])
        stage_out_vr = stage_lib.references(["x.position", "x.velocity", "y.position", "y.velocity"])
        ctrl_in_vr = ctrl_lib.references(["position", "velocity", "reference_position", "reference_velocity"])
        ctrl_out_vr = ctrl_lib.references(["i_q"])
        stage_in, stage_out = (ctypes.c_double * 4)(), (ctypes.c_double * 4)()
        x_in, y_in, x_out, y_out = (ctypes.c_double * 4)(), (ctypes.c_double * 4)(), (ctypes.c_double * 1)(), \
            (ctypes.c_double * 1)()
        load_x, load_y = sources[disturbance("x")], sources[disturbance("y")]
        ref_x, ref_y = sources[reference("x")], sources[reference("y")]
        rate_x, rate_y = sources[reference_velocity("x")], sources[reference_velocity("y")]
        if len(ref_x) <= steps:
            raise ValueError(f"{len(ref_x)} precomputed source values for {steps} steps")
        stage = self._open(STAGE, duration)
        cx = self._open(ctrl_x, duration)
        cy = self._open(ctrl_y, duration)
        set_stage, get_stage, step_stage = stage_lib.lib.fmi2SetReal, stage_lib.lib.fmi2GetReal, stage_lib.lib.fmi2DoStep
        set_ctrl, get_ctrl, step_ctrl = ctrl_lib.lib.fmi2SetReal, ctrl_lib.lib.fmi2GetReal, ctrl_lib.lib.fmi2DoStep

        def exchange(k: int) -> None:
            """The master's initial exchange: each instance's inputs from the newest values, its outputs re-read."""
            stage_in[:] = [x_out[0], y_out[0], load_x[k], load_y[k]]
            x_in[:] = [stage_out[0], stage_out[1], ref_x[k], rate_x[k]]
            y_in[:] = [stage_out[2], stage_out[3], ref_y[k], rate_y[k]]
            if (set_stage(stage, stage_in_vr, 4, stage_in) or get_stage(stage, stage_out_vr, 4, stage_out)
                    or set_ctrl(cx, ctrl_in_vr, 4, x_in) or get_ctrl(cx, ctrl_out_vr, 1, x_out)
                    or set_ctrl(cy, ctrl_in_vr, 4, y_in) or get_ctrl(cy, ctrl_out_vr, 1, y_out)):
                raise _fail("the ctypes loop: the initial exchange", self.messages)

        if (get_stage(stage, stage_out_vr, 4, stage_out) or get_ctrl(cx, ctrl_out_vr, 1, x_out)
                or get_ctrl(cy, ctrl_out_vr, 1, y_out)):
            raise _fail("the ctypes loop: the initial outputs", self.messages)
        for _ in range(3):                           # as Execution: once per instance, in initialization mode
            exchange(0)
        for component, lib in ((stage, stage_lib.lib), (cx, ctrl_lib.lib), (cy, ctrl_lib.lib)):
            if lib.fmi2ExitInitializationMode(component):
                raise _fail("the ctypes loop: fmi2ExitInitializationMode", self.messages)
        exchange(0)
        for k in range(steps):
            t = k * step
            stage_in[0], stage_in[1], stage_in[2], stage_in[3] = x_out[0], y_out[0], load_x[k], load_y[k]
            if (set_stage(stage, stage_in_vr, 4, stage_in) or step_stage(stage, t, step, 1)
                    or get_stage(stage, stage_out_vr, 4, stage_out)):
                raise _fail(f"the ctypes loop: the stage at t = {t:g} s", self.messages)
            x_in[0], x_in[1], x_in[2], x_in[3] = stage_out[0], stage_out[1], ref_x[k], rate_x[k]
            if set_ctrl(cx, ctrl_in_vr, 4, x_in) or step_ctrl(cx, t, step, 1) or get_ctrl(cx, ctrl_out_vr, 1, x_out):
                raise _fail(f"the ctypes loop: controller_x at t = {t:g} s", self.messages)
            y_in[0], y_in[1], y_in[2], y_in[3] = stage_out[2], stage_out[3], ref_y[k], rate_y[k]
            if set_ctrl(cy, ctrl_in_vr, 4, y_in) or step_ctrl(cy, t, step, 1) or get_ctrl(cy, ctrl_out_vr, 1, y_out):
                raise _fail(f"the ctypes loop: controller_y at t = {t:g} s", self.messages)
            if record is not None:
                record.append(((k + 1) * step, stage_out[0], stage_out[2]))
        for component, lib in ((stage, stage_lib.lib), (cx, ctrl_lib.lib), (cy, ctrl_lib.lib)):
            lib.fmi2Terminate(component)
            lib.fmi2FreeInstance(component)
        return stage_out[0], stage_out[2]


# -- the slaves' own Python, no FMI ------------------------------------------------------------
class SlaveLoop:
    """The slave classes of ``fmus/``, staged into ``staging`` as ``cosim build-fmus`` stages them (each with its
    ``<stem>_lib``), instantiated in this process and called as pythonfmu's C layer calls them.

    pythonfmu FMUs share this process's ``sys.modules``: a slave module an FMU has already imported (under the
    same name) is the one used, the same source if the FMUs were built from ``fmus/``.
    """

    def __init__(self, system: SystemSpec, staging: Path) -> None:
        self.system = system
        self._classes: dict[str, type] = {}
        models = {Path(spec.fmu).stem for spec in system.instances}
        for source in FMU_SOURCES:
            if source.model_name in models:
                script = stage_slave(source, staging)
                if str(staging) not in sys.path:
                    sys.path.insert(0, str(staging))
                self._classes[source.model_name] = getattr(importlib.import_module(script.stem), source.model_name)

    def _open(self, name: str, duration: float):
        spec = next(s for s in self.system.instances if s.name == name)
        slave = self._classes[Path(spec.fmu).stem](instance_name=name, resources=None, visible=False)
        references = {v.name: vr for vr, v in slave.vars.items()}
        for parameter, value in spec.parameters.items():
            vr = [references[parameter]]
            if isinstance(slave.vars[vr[0]], Real):
                slave.set_real(vr, [float(value)])
            else:
                slave.set_integer(vr, [int(value)])
        slave.setup_experiment(0.0, duration, None)
        slave.enter_initialization_mode()
        return slave, references

    def run(self, duration: float, step: float, sources: dict[str, list[float]],
            record: list[tuple[float, float, float]] | None = None) -> tuple[float, float]:
        """As ``FmiLoop.run``, with the slaves' ``set_real``, ``do_step`` and ``get_real`` called directly."""
        steps = round(duration / step)
        stage, stage_vr = self._open(STAGE, duration)
        cx, x_vr = self._open(controller_name("x"), duration)
        cy, _ = self._open(controller_name("y"), duration)
        stage_in_vr = [stage_vr[n] for n in ("x.i_q", "y.i_q", "x.T_L", "y.T_L")]
        stage_out_vr = [stage_vr[n] for n in ("x.position", "x.velocity", "y.position", "y.velocity")]
        ctrl_in_vr = [x_vr[n] for n in ("position", "velocity", "reference_position", "reference_velocity")]
        ctrl_out_vr = [x_vr["i_q"]]
        load_x, load_y = sources[disturbance("x")], sources[disturbance("y")]
        ref_x, ref_y = sources[reference("x")], sources[reference("y")]
        rate_x, rate_y = sources[reference_velocity("x")], sources[reference_velocity("y")]
        stage_out, x_out, y_out = stage.get_real(stage_out_vr), cx.get_real(ctrl_out_vr), cy.get_real(ctrl_out_vr)

        def exchange() -> None:
            nonlocal stage_out, x_out, y_out
            stage.set_real(stage_in_vr, [x_out[0], y_out[0], load_x[0], load_y[0]])
            stage_out = stage.get_real(stage_out_vr)
            cx.set_real(ctrl_in_vr, [stage_out[0], stage_out[1], ref_x[0], rate_x[0]])
            x_out = cx.get_real(ctrl_out_vr)
            cy.set_real(ctrl_in_vr, [stage_out[2], stage_out[3], ref_y[0], rate_y[0]])
            y_out = cy.get_real(ctrl_out_vr)

        for _ in range(3):
            exchange()
        for slave in (stage, cx, cy):
            slave.exit_initialization_mode()
        exchange()
        for k in range(steps):
            t = k * step
            stage.set_real(stage_in_vr, [x_out[0], y_out[0], load_x[k], load_y[k]])
            if not stage.do_step(t, step):
                raise SystemExit(f"error: the slaves' loop: the stage refused the step at t = {t:g} s")
            stage_out = stage.get_real(stage_out_vr)
            cx.set_real(ctrl_in_vr, [stage_out[0], stage_out[1], ref_x[k], rate_x[k]])
            if not cx.do_step(t, step):
                raise SystemExit(f"error: the slaves' loop: controller_x refused the step at t = {t:g} s")
            x_out = cx.get_real(ctrl_out_vr)
            cy.set_real(ctrl_in_vr, [stage_out[2], stage_out[3], ref_y[k], rate_y[k]])
            if not cy.do_step(t, step):
                raise SystemExit(f"error: the slaves' loop: controller_y refused the step at t = {t:g} s")
            y_out = cy.get_real(ctrl_out_vr)
            if record is not None:
                record.append(((k + 1) * step, stage_out[0], stage_out[2]))
        for slave in (stage, cx, cy):
            slave.terminate()
        return stage_out[0], stage_out[2]


# -- per macro step: the master, the ctypes loop and the slaves in rounds ----------------------
def _timed(run: Callable[[], object]) -> tuple[float, object]:
    started = time.perf_counter()
    result = run()
    return time.perf_counter() - started, result


def _master(scenario: Scenario, fmu_dir: Path | None) -> tuple[float, object]:
    wall, result = _timed(lambda: simulate(scenario, fmu_dir))
    if result.status != "complete":
        raise SystemExit(f"error: the master's run of {scenario.duration:g} s did not complete: {result.reason}")
    return wall, result


def _fmi_seconds(result) -> float:
    return sum(calls["total_s"] for calls in result.details["fmi_calls"].values())


def agreement_with_master(base: Scenario, duration: float, fmu_dir: Path | None, loop: FmiLoop,
                          slaves: SlaveLoop) -> dict:
    """The stage positions of both loops against the master's at every communication point up to ``duration``."""
    scenario = with_overrides(base, duration=duration)
    _, result = _master(scenario, fmu_dir)
    frame = result.results
    master = frame[list(POSITIONS)].to_numpy()[1:]
    sources = source_values(loop.system, scenario.step, round(duration / scenario.step))
    figures = {"duration_s": duration, "steps": len(master), "within_s": AGREEMENT}
    for name, runner in (("ctypes_loop", loop), ("slaves", slaves)):
        rows: list[tuple[float, float, float]] = []
        runner.run(duration, scenario.step, sources, rows)
        times = [r[0] for r in rows]
        positions = [[r[1], r[2]] for r in rows]
        time_offset = float(max(abs(a - b) for a, b in zip(times, frame["time"].to_numpy()[1:])))
        errors = [float(max(abs(p[i] - m[i]) for p, m in zip(positions, master))) for i in range(2)]
        final = [float(abs(positions[-1][i] - master[-1][i])) for i in range(2)]
        figures[name] = {"max_abs_x": errors[0], "max_abs_y": errors[1], "final_abs_x": final[0],
                         "final_abs_y": final[1], "time_offset_s": time_offset,
                         "agrees": len(rows) == len(master) and max(errors) <= AGREEMENT}
    return figures


def per_step_rounds(base: Scenario, durations: Sequence[float], rounds: int, fmu_dir: Path | None,
                    loop: FmiLoop, slaves: SlaveLoop, warm_up: bool = True) -> dict:
    """``rounds`` rounds of the master, the ctypes loop and the slaves at both durations, interleaved; per round
    the per-step time of each is the difference of its two wall times over the difference of the steps."""
    short, long = sorted(durations)
    scenarios = {d: with_overrides(base, duration=d) for d in (short, long)}
    steps = {d: round(d / base.step) for d in (short, long)}
    sources = source_values(loop.system, base.step, steps[long])
    kinds = ("master", "master_execution", "fmi_calls", "ctypes_loop", "slaves")
    walls: dict[str, dict[float, list[float]]] = {k: {short: [], long: []} for k in kinds}
    stepping: set[str] = set()
    if warm_up:
        _master(scenarios[short], fmu_dir)
        loop.run(short, base.step, sources)
        slaves.run(short, base.step, sources)
    for _ in range(rounds):
        for d in (short, long):
            wall, result = _master(scenarios[d], fmu_dir)
            walls["master"][d].append(wall)
            walls["master_execution"][d].append(result.wall_time)
            walls["fmi_calls"][d].append(_fmi_seconds(result))
            stepping.add(result.details["stepping"])
            walls["ctypes_loop"][d].append(_timed(lambda: loop.run(d, base.step, sources))[0])
            walls["slaves"][d].append(_timed(lambda: slaves.run(d, base.step, sources))[0])
    extra = steps[long] - steps[short]
    per_step = {k: [(b - a) / extra for a, b in zip(walls[k][short], walls[k][long])] for k in kinds}
    share = [f / m for f, m in zip(per_step["fmi_calls"], per_step["master_execution"])]
    above = paired(per_step["ctypes_loop"], per_step["master"])
    crossing = paired(per_step["slaves"], per_step["ctypes_loop"])
    return {"durations_s": [short, long], "steps": [steps[short], steps[long]], "rounds": rounds,
            "master_stepping": sorted(stepping),
            "wall_s": {k: {str(d): v for d, v in walls[k].items()} for k in kinds},
            "per_step_s": per_step,
            **{f"{k}_us": statistics.median(per_step[k]) * US for k in kinds},
            **{f"{k}_quartiles_us": [q * US for q in quartiles(per_step[k])] for k in kinds},
            "master_above_loop_us": above["difference_median"] * US,
            "master_above_loop_quartiles_us": [q * US for q in above["difference_quartiles"]],
            "master_over_loop": above["ratio_median"], "master_over_loop_quartiles": above["ratio_quartiles"],
            "loop_above_slaves_us": crossing["difference_median"] * US,
            "loop_over_slaves": crossing["ratio_median"],
            "fmi_call_share": statistics.median(share), "fmi_call_share_quartiles": quartiles(share),
            "loop_share_of_master": 1.0 / above["ratio_median"]}


# -- libcosim on the exported system -----------------------------------------------------------
def libcosim_pairs(base: Scenario, duration: float, pairs: int, fmu_dir: Path | None) -> dict:
    """Interleaved whole runs of the exported system: our master (Jacobi) and libcosim (its fixed-step, Jacobi)."""
    scenario = with_overrides(base, duration=duration)
    ours, theirs, agreed = [], [], None
    with private_temp_dir() as folder:
        system = standalone_system(scenario, fmu_dir)
        osp = write_osp(system, scenario, folder / "osp").parent
        for _ in range(pairs):
            a = run_master(system, scenario)
            b = run_libcosim(osp, scenario)
            ours.append(a.wall_time)
            theirs.append(b.wall_time)
            agreed = agreed or agreement(b, a, scenario.step)
    compared = paired(theirs, ours)
    return {"duration_s": duration, "steps": round(duration / scenario.step), "pairs": pairs,
            "instances": [spec.name for spec in system.instances],
            "ours_s": ours, "libcosim_s": theirs, "ours_median_s": statistics.median(ours),
            "libcosim_median_s": statistics.median(theirs), "ours_over_libcosim": compared["ratio_median"],
            "ours_over_libcosim_quartiles": compared["ratio_quartiles"],
            "agreement": {"max_abs_x": agreed[f"max_abs[{POSITIONS[0]}]"],
                          "max_abs_y": agreed[f"max_abs[{POSITIONS[1]}]"], "agrees_until_s": agreed["agrees_until"]}}


def monolithic_runs(base: Scenario, duration: float, runs: int) -> dict:
    scenario = with_overrides(base, duration=duration)
    walls = []
    for _ in range(runs):
        wall, result = _timed(lambda: simulate_monolithic(scenario))
        if result.status != "complete":
            raise SystemExit(f"error: the monolithic run did not complete: {result.reason}")
        walls.append(wall)
    return {"duration_s": duration, "runs": runs, "wall_s": walls, "wall_median_s": statistics.median(walls)}


# -- `cosim run` as a command ------------------------------------------------------------------
#: the `cosim` command (its entry point, cosim.__main__.program, which leaves without Python's own exit), with a
#: timestamp on stderr at each milestone; the supervised worker is forked, so the patches and the marks reach it too
DRIVER = r"""
import os, time
def mark(label):
    os.write(2, f"@@ {label} {time.monotonic()!r}\n".encode())
mark("interpreter")
from cosim.__main__ import program
from cosim.master.execution import Execution
from cosim.master.kernel.steps import CompiledSteps
from cosim.runs import run_files as run
mark("imported")
initialize, advance, compiled_run, write_results = (Execution.initialize, Execution.advance, CompiledSteps.run,
                                                    run.write_results)
def initialize_marked(self):
    mark("fmus")
    initialize(self)
def first_step(original):
    def marked(*args, **kwargs):
        mark("first_step")
        Execution.advance, CompiledSteps.run = advance, compiled_run
        return original(*args, **kwargs)
    return marked
def write_marked(*args, **kwargs):
    mark("writing")
    written = write_results(*args, **kwargs)
    mark("written")
    return written
Execution.initialize, run.write_results = initialize_marked, write_marked
Execution.advance, CompiledSteps.run = first_step(advance), first_step(compiled_run)
program()
"""
#: the milestones, in order, and the phase that ends at each
PHASES = (("interpreter", "interpreter start-up"), ("imported", "imports of the command and the run"),
          ("fmus", "scenario, folder, worker fork"), ("first_step", "FMUs unpacked, instantiated, initialized"),
          ("writing", "steps, rows read back, eq. 21"), ("written", "writing and plots"), ("exit", "exit"))


@dataclass(frozen=True)
class Baseline:
    """A commit's own ``cosim`` (its source tree, ``tree``) and the FMUs that its ``build-fmus`` built."""

    commit: str
    tree: Path
    fmu_dir: Path

    def where(self) -> dict:
        """``subprocess.run``'s ``env`` and ``cwd`` for a command of this commit: in its tree (``python -c`` and
        ``-m`` put the working directory first on ``sys.path``: a checkout's own ``cosim`` would win)."""
        return {"env": {**os.environ, "PYTHONPATH": str(self.tree)}, "cwd": self.tree}


@contextlib.contextmanager
def staged_baseline(commit: str) -> Iterator[Baseline]:
    """``commit``'s ``cosim/`` and ``fmus/`` in a temporary folder, with its FMUs built there by its own code."""
    with tempfile.TemporaryDirectory(prefix="bench_floor_baseline_") as folder:
        baseline = Baseline(commit, extract(commit, Path(folder) / "tree", ("cosim", "fmus")), Path(folder) / "fmus")
        imported = subprocess.run([sys.executable, "-c", "import cosim; print(cosim.__file__)"], **baseline.where(),
                                  capture_output=True, text=True, check=True).stdout.strip()
        if not Path(imported).is_relative_to(baseline.tree):
            raise SystemExit(f"error: the baseline's cosim is imported from {imported}, not from its staged tree")
        built = subprocess.run([sys.executable, "-m", "cosim", "build-fmus", "--dest", str(baseline.fmu_dir)],
                               **baseline.where(), capture_output=True, text=True)
        if built.returncode != 0:
            raise SystemExit(f"error: {commit}'s build-fmus exited with {built.returncode}:\n{built.stderr[-2000:]}")
        yield baseline


def cosim_command() -> list[str]:
    script = Path(sys.executable).with_name("cosim")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "cosim"]


def _run_command(command: list[str], out: Path, baseline: Baseline | None = None) -> tuple[float, str]:
    """Run ``command`` writing into ``out``; with ``baseline``, in its tree with its environment."""
    started = time.monotonic()
    done = subprocess.run([*command, "--out", str(out)], capture_output=True, text=True,
                          **(baseline.where() if baseline else {}))
    wall = time.monotonic() - started
    if done.returncode != 0:
        raise SystemExit(f"error: {' '.join(command)} exited with {done.returncode}:\n{done.stderr[-2000:]}")
    return wall, done.stderr


def _phases(launched: float, ended: float, stderr: str) -> dict[str, float]:
    marks = {parts[1]: float(parts[2]) for parts in (line.split() for line in stderr.splitlines())
             if len(parts) == 3 and parts[0] == "@@"}
    marks["exit"] = ended
    missing = [label for label, _ in PHASES if label not in marks]
    if missing:
        raise SystemExit(f"error: the timestamped `cosim run` left no mark {', '.join(missing)}:\n{stderr[-2000:]}")
    times, previous = {}, launched
    for label, _ in PHASES:
        times[label] = marks[label] - previous
        previous = marks[label]
    times["startup"] = marks["first_step"] - launched
    return times


def _run_arguments(scenario_path: str, duration: float | None, fmu_dir: Path | None) -> list[str]:
    return ["run", scenario_path, *(["--duration", repr(duration)] if duration is not None else []),
            *(["--fmu-dir", str(fmu_dir)] if fmu_dir is not None else [])]


def command_pairs(scenario_path: str, duration: float | None, pairs: int, fmu_dir: Path | None = None,
                  baseline: Baseline | None = None) -> dict:
    """``pairs`` interleaved runs of ``cosim run`` (the command) and of the same with timestamps (``DRIVER``);
    with ``baseline``, each pair begins with the baseline's ``cosim run`` (on its FMUs), in the same folder."""
    arguments = _run_arguments(scenario_path, duration, fmu_dir)
    command, driver = [*cosim_command(), *arguments], [sys.executable, "-c", DRIVER, *arguments]
    walls, driven, phases, theirs = [], [], [], []
    with tempfile.TemporaryDirectory(prefix="bench_floor_") as folder:
        for i in range(pairs):
            if baseline is not None:
                theirs.append(_run_command([*cosim_command(), *_run_arguments(str(Path(scenario_path).resolve()),
                                                                               duration, baseline.fmu_dir)],
                                           Path(folder) / f"baseline{i}", baseline)[0])
            walls.append(_run_command(command, Path(folder) / f"plain{i}")[0])
            launched = time.monotonic()
            wall, stderr = _run_command(driver, Path(folder) / f"marked{i}")
            driven.append(wall)
            phases.append(_phases(launched, launched + wall, stderr))
    labels = [label for label, _ in PHASES] + ["startup"]
    figures = {"duration_s": duration, "pairs": pairs, "command": " ".join(["cosim", *arguments]),
               "wall_s": walls, "wall_median_s": statistics.median(walls), "timestamped_wall_s": driven,
               "timestamped_over_plain": paired(walls, driven)["ratio_median"],
               "phases_median_s": {label: statistics.median(p[label] for p in phases) for label in labels}}
    if baseline is not None:
        compared = paired(theirs, walls)
        figures["baseline"] = {"commit": baseline.commit, "wall_s": theirs, "wall_median_s": statistics.median(theirs),
                               "ours_over_baseline": compared["ratio_median"],
                               "ours_over_baseline_quartiles": compared["ratio_quartiles"]}
    return figures


def top_level_imports(stderr: str, top: int) -> dict:
    """From ``-X importtime``'s lines (``import time: self | cumulative | name``, indented two spaces a level):
    the total of the top-level imports and the ``top`` dearest by cumulative time."""
    modules = []
    for line in stderr.splitlines():
        parts = line.split("|")
        if line.startswith("import time:") and len(parts) == 3 and parts[1].strip().isdigit():
            name = parts[2]
            if name.startswith(" ") and not name.startswith("  "):
                modules.append((name.strip(), int(parts[1]) * 1e-6))
    modules.sort(key=lambda m: -m[1])
    return {"total_s": sum(t for _, t in modules), "top": [{"module": m, "cumulative_s": t} for m, t in modules[:top]]}


def import_times(scenario_path: str, duration: float, fmu_dir: Path | None = None, top: int = 8) -> dict:
    """``python -X importtime`` of a 1-step ``cosim run`` (the forked worker's imports included)."""
    with tempfile.TemporaryDirectory(prefix="bench_floor_") as folder:
        _, stderr = _run_command([sys.executable, "-X", "importtime", "-m", "cosim",
                                  *_run_arguments(scenario_path, duration, fmu_dir)], Path(folder) / "run")
    return top_level_imports(stderr, top)


def _short(file: str) -> str:
    """A profiled function's file by its folder and name (``fmpy/fmi1.py``), enough to tell whose it is."""
    return "/".join(Path(file).parts[-2:])


def profile(base: Scenario, duration: float, fmu_dir: Path | None, top: int) -> dict:
    """cProfile of ``simulate`` over ``duration``: the ``top`` functions by their own time."""
    scenario = with_overrides(base, duration=duration)
    profiler = cProfile.Profile()
    profiler.enable()
    simulate(scenario, fmu_dir)
    profiler.disable()
    stats = pstats.Stats(profiler)
    rows = sorted(stats.stats.items(), key=lambda item: -item[1][2])[:top]
    return {"duration_s": duration, "total_s": stats.total_tt,
            "top": [{"function": f"{_short(file)}:{line}({name})", "calls": calls, "own_s": own,
                     "cumulative_s": cumulative}
                    for (file, line, name), (_, calls, own, cumulative, _) in rows]}


# -- the whole bench ---------------------------------------------------------------------------
@contextlib.contextmanager
def loops(system: SystemSpec) -> Iterator[tuple[FmiLoop, SlaveLoop]]:
    """Both loops over ``system``, their FMUs and slave sources in a temporary folder (removed afterwards, and
    taken off ``sys.path`` again)."""
    with tempfile.TemporaryDirectory(prefix="bench_floor_") as folder:
        fmus, staging = Path(folder) / "fmus", Path(folder) / "slaves"
        fmus.mkdir()
        staging.mkdir()
        try:
            yield FmiLoop(system, fmus), SlaveLoop(system, staging)
        finally:
            if str(staging) in sys.path:
                sys.path.remove(str(staging))


def measure(scenario_path: str, settings: Settings = Settings(), fmu_dir: Path | None = None) -> dict:
    """Every figure of the bench, as written to floor.json (see the module's docstring)."""
    base = load_scenario(scenario_path)
    if base.coupling != "gauss-seidel" or base.own_system is not None:
        raise SystemExit(f"error: {scenario_path}: the bench measures the built-in system under Gauss-Seidel")
    system = build_system(base, fmu_dir)
    figures: dict = {"date": date.today().isoformat(), "machine": machine(), "scenario": scenario_path,
                     "step_s": base.step, "coupling": base.coupling, "settings": dataclasses.asdict(settings)}
    with loops(system) as (loop, slaves):
        figures["agreement"] = agreement_with_master(base, min(settings.durations), fmu_dir, loop, slaves)
        figures["per_step"] = per_step_rounds(base, settings.durations, settings.rounds, fmu_dir, loop, slaves,
                                              settings.warm_up)
    figures["libcosim"] = libcosim_pairs(base, settings.libcosim_duration, settings.libcosim_pairs, fmu_dir)
    figures["monolithic"] = monolithic_runs(base, settings.monolithic_duration, settings.monolithic_runs)
    figures["one_step_run"] = command_pairs(scenario_path, base.step, settings.startup_pairs, fmu_dir)
    figures["imports"] = import_times(scenario_path, base.step, fmu_dir)
    figures["whole_run"] = None
    if settings.whole_pairs:
        with staged_baseline(settings.baseline) as baseline:
            figures["whole_run"] = command_pairs(scenario_path, settings.whole_duration, settings.whole_pairs, fmu_dir,
                                                 baseline)
        whole, one = figures["whole_run"], figures["one_step_run"]
        extra_steps = round((settings.whole_duration or base.duration) / base.step) - 1
        whole["per_step_us"] = (whole["wall_median_s"] - one["wall_median_s"]) / extra_steps * US
    figures["profile"] = (profile(base, settings.profile_duration, fmu_dir, settings.profile_top)
                          if settings.profile_top else None)
    figures["targets"] = verdicts(figures)
    return figures


def verdicts(figures: dict) -> dict:
    """Each target of issue 12 beside its figure (the whole run's from the plain command, the rest timestamped)."""
    whole = figures["whole_run"] or figures["one_step_run"]
    measured = {"master_above_loop_us": figures["per_step"]["master_above_loop_us"],
                "ours_over_libcosim": figures["libcosim"]["ours_over_libcosim"],
                "cosim_run_over_baseline": (figures["whole_run"]["baseline"]["ours_over_baseline"]
                                            if figures["whole_run"] else None),
                "startup_s": figures["one_step_run"]["phases_median_s"]["startup"],
                "writing_and_plots_s": whole["phases_median_s"]["written"]}
    return {key: {"target": target, "measured": measured[key],
                  "met": None if measured[key] is None else measured[key] <= target}
            for key, target in TARGETS.items()}


def print_table(figures: dict) -> None:
    m, step, lib = figures["machine"], figures["per_step"], figures["libcosim"]
    targets = figures["targets"]

    def verdict(key: str) -> str:
        t = targets[key]
        return "(not measured)" if t["met"] is None else f"target <= {t['target']:g}: {'met' if t['met'] else 'NOT met'}"

    print(f"floor bench: {figures['scenario']}, step {figures['step_s']:g} s, {figures['coupling']}; {m['cpus']} cores, "
          f"pinned to {m['pinned_to_cores']}; {figures['date']}")
    a = figures["agreement"]
    for name in ("ctypes_loop", "slaves"):
        g = a[name]
        print(f"  {name:12} vs master over {a['duration_s']:g} s ({a['steps']} points): max |dx| {g['max_abs_x']:.1e}, "
              f"|dy| {g['max_abs_y']:.1e}; at the end {g['final_abs_x']:.1e}, {g['final_abs_y']:.1e}: "
              f"{'agree' if g['agrees'] else 'DIFFER'} within {a['within_s']:g}")
    short, long = step["durations_s"]
    print(f"per macro step (us), {step['rounds']} rounds of {short:g} s and {long:g} s; median [q1, q3]; the master "
          f"stepping {' and '.join(step['master_stepping'])}:")
    for key, label in (("master", "our master, simulate()"), ("master_execution", "  of it the execution"),
                       ("fmi_calls", "  of it inside FMI calls"), ("ctypes_loop", "ctypes loop (FMI floor)"),
                       ("slaves", "slaves' Python, no FMI")):
        q1, q3 = step[f"{key}_quartiles_us"]
        print(f"  {label:28} {step[f'{key}_us']:8.1f}  [{q1:7.1f}, {q3:7.1f}]")
    q1, q3 = step["master_above_loop_quartiles_us"]
    print(f"  master above the loop        {step['master_above_loop_us']:8.1f}  [{q1:7.1f}, {q3:7.1f}]  "
          f"({step['master_above_loop_us'] / 3:.1f} per instance; {verdict('master_above_loop_us')}); "
          f"master / loop {step['master_over_loop']:.2f}")
    print(f"  loop above the slaves        {step['loop_above_slaves_us']:8.1f}  (pythonfmu's C-Python crossing and "
          f"ctypes; loop / slaves {step['loop_over_slaves']:.2f})")
    print(f"  share of the execution's step inside FMI calls (as the master times them): "
          f"{step['fmi_call_share']:.0%}; the loop is {step['loop_share_of_master']:.0%} of the master's step")
    print(f"libcosim, exported system ({', '.join(lib['instances'])}), {lib['duration_s']:g} s, Jacobi, "
          f"{lib['pairs']} pairs: ours {lib['ours_median_s']:.2f} s, libcosim {lib['libcosim_median_s']:.2f} s, "
          f"ours / libcosim {lib['ours_over_libcosim']:.2f} ({verdict('ours_over_libcosim')}); positions differ by "
          f"<= {max(lib['agreement']['max_abs_x'], lib['agreement']['max_abs_y']):.1e}")
    mono = figures["monolithic"]
    print(f"monolithic, {mono['duration_s']:g} s: {mono['wall_median_s']:.2f} s (median of {mono['runs']})")
    for key, title in (("one_step_run", "1-step"), ("whole_run", "whole")):
        run = figures[key]
        if run is None:
            continue
        phases = run["phases_median_s"]
        print(f"`{run['command']}` ({title}): {run['wall_median_s']:.2f} s wall (median of {run['pairs']}; "
              f"timestamped / plain {run['timestamped_over_plain']:.2f})")
        if "baseline" in run:
            b = run["baseline"]
            q1, q3 = b["ours_over_baseline_quartiles"]
            print(f"  {b['commit']}'s `cosim run` {b['wall_median_s']:.2f} s; ours / {b['commit']} "
                  f"{b['ours_over_baseline']:.3f} [{q1:.3f}, {q3:.3f}] ({verdict('cosim_run_over_baseline')})")
        print("  " + ", ".join(f"{text} {phases[label]:.3f}" for label, text in PHASES))
        if "per_step_us" in run:
            print(f"  per step, from the whole and the 1-step command: {run['per_step_us']:.1f} us")
        print(f"  start-up (command to first step) {phases['startup']:.3f} s"
              + (f" ({verdict('startup_s')})" if key == "one_step_run" else "")
              + (f"; writing and plots {phases['written']:.3f} s ({verdict('writing_and_plots_s')})"
                 if key == ("whole_run" if figures["whole_run"] else "one_step_run") else ""))
    imports = figures["imports"]
    print(f"imports of a 1-step `cosim run` (python -X importtime): {imports['total_s']:.3f} s; top: "
          + ", ".join(f"{i['module']} {i['cumulative_s']:.3f}" for i in imports["top"]))
    if figures["profile"]:
        p = figures["profile"]
        print(f"cProfile of simulate() over {p['duration_s']:g} s ({p['total_s']:.2f} s profiled), by own time:")
        print(f"  {'own s':>7} {'cum s':>7} {'calls':>8}  function")
        for row in p["top"]:
            print(f"  {row['own_s']:7.3f} {row['cumulative_s']:7.3f} {row['calls']:8d}  {row['function']}")


def main(argv: list[str] | None = None) -> int:
    defaults = Settings()
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="scenarios/paper_circle.yaml")
    parser.add_argument("--durations", type=float, nargs=2, default=list(defaults.durations), metavar="S",
                        help=f"the two durations of the per-step rounds (default: {defaults.durations[0]:g} "
                             f"{defaults.durations[1]:g})")
    parser.add_argument("--rounds", type=int, default=defaults.rounds,
                        help=f"rounds of master, ctypes loop and slaves (default: {defaults.rounds})")
    parser.add_argument("--libcosim-pairs", type=int, default=defaults.libcosim_pairs,
                        help=f"pairs of runs against libcosim, {defaults.libcosim_duration:g} s each "
                             f"(default: {defaults.libcosim_pairs})")
    parser.add_argument("--monolithic-runs", type=int, default=defaults.monolithic_runs,
                        help=f"monolithic runs of {defaults.monolithic_duration:g} s (default: "
                             f"{defaults.monolithic_runs})")
    parser.add_argument("--startup-pairs", type=int, default=defaults.startup_pairs,
                        help=f"pairs of 1-step `cosim run` commands (default: {defaults.startup_pairs})")
    parser.add_argument("--whole-pairs", type=int, default=defaults.whole_pairs,
                        help=f"pairs of the scenario's whole `cosim run` and the baseline's (default: "
                             f"{defaults.whole_pairs}; 0: none)")
    parser.add_argument("--baseline", default=defaults.baseline,
                        help=f"the commit whose `cosim run` the whole run is compared with (default: "
                             f"{defaults.baseline})")
    parser.add_argument("--profile", type=int, default=defaults.profile_top, metavar="N",
                        help=f"print the top N functions of a profiled simulate() (default: {defaults.profile_top}; "
                             f"0: no profile)")
    add_pin_arguments(parser)
    parser.add_argument("--out", default="results/bench")
    args = parser.parse_args(argv)
    if min(args.rounds, args.libcosim_pairs, args.monolithic_runs, args.startup_pairs) < 1 or args.whole_pairs < 0 \
            or args.durations[0] == args.durations[1]:
        parser.error("the counts must be at least 1 (--whole-pairs and --profile at least 0) and the two "
                     "--durations must differ")
    pin_as_asked(args)
    settings = dataclasses.replace(defaults, durations=tuple(args.durations), rounds=args.rounds,
                                   libcosim_pairs=args.libcosim_pairs, monolithic_runs=args.monolithic_runs,
                                   startup_pairs=args.startup_pairs, whole_pairs=args.whole_pairs,
                                   baseline=args.baseline, profile_top=args.profile)
    figures = measure(args.scenario, settings)
    print_table(figures)
    print(f"wrote {write_json(Path(args.out) / 'floor.json', figures)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
