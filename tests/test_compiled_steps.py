"""The compiled step loop (``cosim/master/kernel``) against the Python path it replaces, on real FMUs.

Every comparison runs the same thing twice, once with ``COSIM_COMPILED_STEPS=0`` (the master steps in
Python) and once compiled, and asks for the same bits: the rows, the errors and their messages, the
histories the execution carries on with, the FMI call counts, where the heartbeat says the run was.
"""
from __future__ import annotations

import ctypes
import dataclasses
import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import REPO, SCENARIOS

from cosim.errors import CosimError, RunInterrupted, SimulationDiverged
from cosim.master.algorithms.error_control import ErrorControlled, StepControl
from cosim.master.algorithms.fixed_step import GaussSeidel, make_algorithm
from cosim.master.block_recorder import BlockRecorder, RecordedBlock
from cosim.master.execution import Execution
from cosim.master.fmi.fmu_loader import FmuLoader
from cosim.master.fmi.fmu_log import FmuLog
from cosim.master.fmi.heartbeat import CallStatistics, Heartbeat
from cosim.master.kernel import library, steps
from cosim.master.kernel.steps import BLOCK_STEPS
from cosim.master.manipulators import CompiledChanges
from cosim.master.observers import CsvStreamObserver, LastValueObserver, OutputInterval, RecordingObserver
from cosim.master.system_spec import Connection, InstanceSpec, Source, SystemSpec, VariableRef
from cosim.models.signals import Sinusoid
from cosim.runs.cosimulation import simulate
from cosim.scenario.scenario_loader import load_scenario
from cosim.xy.xy_system import build_system

pytestmark = [
    pytest.mark.skipif(os.environ.get(library.SWITCH) == "0", reason=f"{library.SWITCH}=0 in the environment"),
    pytest.mark.skipif(library.library_path() is None and shutil.which(os.environ.get("CC", "cc")) is None,
                       reason="no C compiler: pip install could not build the compiled step loop"),
]


@pytest.fixture
def python_path(monkeypatch):
    """Within the block, the master steps in Python."""
    def switch(on: bool) -> None:
        if on:
            monkeypatch.setenv(library.SWITCH, "0")
        else:
            monkeypatch.delenv(library.SWITCH, raising=False)
    return switch


def both(python_path, run):
    """``run()`` on the Python path, then compiled."""
    python_path(True)
    first = run()
    python_path(False)
    return first, run()


def _doctored(change):
    """``library.read_fields`` with ``change(fields, sizes, constants)`` applied to what the library says."""
    read = library.read_fields

    def read_fields(loaded):
        fields, sizes, constants = read(loaded)
        return change(list(fields), dict(sizes), dict(constants))
    return read_fields


def _moved(fields, sizes, constants):
    """struct instance's n_in and n_out exchanged: two int64 fields, the same size, each at the other's offset."""
    at = {f.name: f for f in fields if f.structure == "instance"}
    swapped = {"n_in": at["n_out"].offset, "n_out": at["n_in"].offset}
    return ([dataclasses.replace(f, offset=swapped[f.name]) if f.structure == "instance" and f.name in swapped else f
             for f in fields], sizes, constants)


def _field_changed(which, **changes):
    """A change for ``_doctored``: the fields ``which`` picks get ``changes``."""
    def change(fields, sizes, constants):
        return [dataclasses.replace(f, **changes) if which(f) else f for f in fields], sizes, constants
    return change


def test_the_library_is_built_and_one_of_another_source_or_layout_is_not_used(monkeypatch, tmp_path, fmu_dir):
    assert library.unavailable() is None, library.unavailable()
    edited = tmp_path / "step_block.c"
    edited.write_text(library.SOURCE.read_text() + "/* one more line */\n")
    kinds = _field_changed(lambda x: x.name == "ring", kind="P_I32")
    retyped = _field_changed(lambda x: x.name == "bound", c_type="int64_t")
    beat = _field_changed(lambda x: (x.structure, x.name) == ("heartbeat", "time"), offset=16)
    for change, refusal in (
            (("SOURCE", edited), "was built from another step_block.c"),
            (("read_fields", _doctored(_moved)), "struct instance, field n_in: the C compiler put it at byte "),
            (("read_fields", _doctored(kinds)), "struct instance, field ring: kind P_I32 is not one library.py knows"),
            (("read_fields", _doctored(retyped)), "struct plan, field bound: kind F64 is int64_t in C, double to "),
            (("read_fields", _doctored(beat)), "struct heartbeat: "),
            (("read_fields", _doctored(lambda f, s, c: (f, {**s, "plan": s["plan"] + 8}, c))),
             "struct plan: "),
            (("read_fields", _doctored(lambda f, s, c: (f, s, {k: v for k, v in c.items() if k != "DIVERGED"}))),
             "declares no constant DIVERGED")):
        monkeypatch.setattr(library, *change)
        library._loaded.cache_clear()
        try:
            assert refusal in library.unavailable()
            with xy_execution(fmu_dir) as ex:                # and the master steps in Python, saying why
                ex.run_until(2e-4)
                assert refusal in ex.stepping
        finally:
            monkeypatch.undo()
            library._loaded.cache_clear()
    assert library.unavailable() is None


def test_the_structures_are_built_from_the_library_s_own_table_field_by_field():
    """One declaration (step_block.c's field lists): the ctypes classes have the C fields in the C order, at the C
    offsets, and take no other attribute; every field steps.py sets is one of them; the constants are the C values;
    the statistics' fields are CallStatistics' and the heartbeat's words Heartbeat's."""
    import ast

    fields, sizes, constants = library.read_fields(ctypes.CDLL(str(library.library_path())))
    shared = library.layout()
    for structure, python in library.STRUCTURES.items():
        cls = getattr(shared, python)
        mine = [f for f in fields if f.structure == structure]
        assert [name for name, _ in cls._fields_] == [f.name for f in mine]
        assert [(getattr(cls, f.name).offset, getattr(cls, f.name).size) for f in mine] == [(f.offset, f.size)
                                                                                          for f in mine]
        assert ctypes.sizeof(cls) == sizes[structure]
        with pytest.raises(AttributeError):
            cls().not_a_field = 1                       # a field C does not have fails at once
    # every attribute steps.py sets on an instance's entry or the plan is a field of the C structure
    tree = ast.parse((Path(steps.__file__)).read_text())
    set_on = {"entry": "instance", "plan": "plan"}
    used = {(set_on[node.value.id], node.attr) for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store)
            and isinstance(node.value, ast.Name) and node.value.id in set_on}
    declared = {(f.structure, f.name) for f in fields}
    assert used and used <= declared, used - declared
    assert [f.name for f in fields if f.structure == "statistics"] == list(CallStatistics.__slots__)
    assert [(f.name, f.offset) for f in fields if f.structure == "heartbeat"] == [
        ("call", Heartbeat.call.offset), ("time", Heartbeat.time.offset)]
    assert (shared.DONE, shared.DIVERGED, shared.FUNCTIONS) == (constants["DONE"], constants["DIVERGED"],
                                                                {1: "fmi2SetReal", 2: "fmi2DoStep", 3: "fmi2GetReal"})


def short(name: str, duration: float, edit: tuple[str, str], tmp_path: Path):
    """A shipped scenario over ``duration``, with ``edit`` (old, new) made to its text."""
    text = (SCENARIOS / name).read_text()
    assert edit[0] in text
    path = tmp_path / name
    path.write_text(text.replace(*edit))
    return dataclasses.replace(load_scenario(path), duration=duration)


# 0.31 s at 2e-4 s is 1550 steps: blocks of growing length up to BLOCK_STEPS, the last one cut short
assert 1550 > 2 * BLOCK_STEPS
CASES = {
    "gauss-seidel": ("paper_circle.yaml", ("", "")),
    "output interval (thinned in C)": ("paper_circle.yaml", ("stage:\n", "output_interval: 1.0e-3\nstage:\n")),
    "jacobi": ("paper_circle.yaml", ("coupling: gauss-seidel", "coupling: jacobi")),
    "perturbed connections": ("noisy_measurement.yaml", ("", "")),
    "recorded parameters": ("paper_circle.yaml", ("stage:\n", "record: [controller_x.k1, stage.y.J]\nstage:\n")),
    "split steps (a reference jumps between grid points)": ("step_response.yaml", ("time: 0.5,", "time: 0.10003,")),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
def test_compiled_runs_give_the_python_paths_rows_bit_for_bit(fmu_dir, tmp_path, python_path, case):
    name, edit = CASES[case]
    scenario = short(name, 0.31, edit, tmp_path)
    python, compiled = both(python_path, lambda: simulate(scenario, fmu_dir))
    assert (python.status, compiled.status) == ("complete", "complete")
    assert python.series.to_dataframe().equals(compiled.series.to_dataframe())
    rows = {"split steps (a reference jumps between grid points)": 1552, "output interval (thinned in C)": 311}
    assert len(compiled.series.to_dataframe()) == rows.get(case, 1551)
    calls = [{n: c["calls"] for n, c in r.details["fmi_calls"].items()} for r in (python, compiled)]
    assert calls[0] == calls[1]


def xy_execution(fmu_dir, coupling="gauss-seidel", observers=(), loader=None, algorithm=None, **kwargs) -> Execution:
    scenario = load_scenario(SCENARIOS / "paper_circle.yaml")
    return Execution(build_system(scenario, fmu_dir), scenario.step,
                     algorithm or make_algorithm(coupling, scenario.order), observers=list(observers),
                     instance_factory=loader, **kwargs)


@pytest.mark.slow
@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_pins_and_a_hand_over_between_the_paths_change_nothing(fmu_dir, python_path, coupling):
    """Compiled blocks, Python steps between them, a pinned input and its release: as all in Python."""
    def run():
        recorder = RecordingObserver()
        with xy_execution(fmu_dir, coupling, [recorder]) as ex:
            ex.run_until(0.05)
            ex.set("stage.x.T_L", 3.0)                     # a source's input, pinned
            ex.set("controller_y.position", 0.5)           # a connection's input, pinned
            ex.run_until(0.1)
            for _ in range(7):
                ex.step()                                  # always Python
            ex.release("stage.x.T_L")
            ex.run_until(0.2)
            state = ex.save()
            histories, tick, refusal = state.histories, state.tick, ex.compiled_refusal
            ex.free(state)
        return recorder.to_dataframe(), histories, tick, refusal

    python, compiled = both(python_path, run)
    assert python[0].equals(compiled[0])
    assert python[1] == compiled[1]                        # the samples the execution carries on with
    assert python[2] == compiled[2] == 1000
    assert python[3] == f"{library.SWITCH}=0" and compiled[3] is None


class _Wobble:
    """A manipulator of one's own: a sinusoid added to what the stage feeds controller_x.position, at each of its
    step starts, and the same said as the compiled loop can do it."""

    def __init__(self):
        self.signal = Sinusoid(0.01, 30.0)

    def bind(self, host):
        self.position = host.input_position(VariableRef("controller_x", "position"))

    def initialize(self, host):
        self.step(host, 0)

    def step(self, host, tick):
        if host.is_due("controller_x", tick):
            host.inputs("controller_x").offsets[self.position] = self.signal.value(host.time_at(tick))

    def compiled_changes(self):
        return CompiledChanges(offsets=(("controller_x", self.position, self.signal),))

    def save(self): pass
    def restore(self, state): pass


@pytest.mark.slow
def test_a_manipulator_of_ones_own_that_declares_its_changes_is_compiled_with_the_python_paths_bits(
        fmu_dir, python_path):
    def run():
        recorder = RecordingObserver()
        with xy_execution(fmu_dir, observers=[recorder], manipulators=[_Wobble()]) as ex:
            ex.run_until(0.1)
            return recorder.to_dataframe(), ex.stepping

    python, compiled = both(python_path, run)
    assert compiled[1] == "compiled" and python[1] == f"python ({library.SWITCH}=0)"
    assert python[0].equals(compiled[0])
    with xy_execution(fmu_dir, observers=[recorder := RecordingObserver()]) as ex:      # the wobble shows
        ex.run_until(0.1)
    assert not recorder.to_dataframe().equals(compiled[0])


@pytest.fixture(scope="module")
def faulty_pair(faulty_fmu):
    def system(fault: str) -> SystemSpec:
        """A sinusoid drives a, a.x feeds b, and b fails as ``fault`` says at 0.05 s."""
        return SystemSpec(
            instances=(InstanceSpec("a", faulty_fmu, {"fault": "none"}),
                       InstanceSpec("b", faulty_fmu, {"fault": fault, "fault_time": 0.05})),
            connections=(Connection(VariableRef("a", "x"), VariableRef("b", "u")),),
            sources=(Source("drive", VariableRef("a", "u"), Sinusoid(1.0, 7.0)),))
    return system


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("fault, error", [("raise", CosimError), ("discard", CosimError),
                                          ("nan", SimulationDiverged)])
def test_a_failure_in_a_block_is_raised_as_the_python_path_raises_it(faulty_pair, python_path, fault, error,
                                                                      coupling):
    def run():
        recorder, loader = RecordingObserver(), FmuLoader()
        ex = Execution(faulty_pair(fault), 1e-3, make_algorithm(coupling), observers=[recorder],
                       instance_factory=loader, record=[VariableRef("b", "x"), VariableRef("b", "fault_time")])
        with ex:
            with pytest.raises(error) as raised:
                ex.run_until(1.0)
            where = loader.heartbeat.where()
            calls = {n: i.statistics.calls for n, i in loader.instances.items()}
            return str(raised.value), recorder.to_dataframe(), ex.tick, where, calls

    python, compiled = both(python_path, run)
    assert python[0] == compiled[0]
    assert python[1].equals(compiled[1])
    assert python[2:] == compiled[2:]
    assert compiled[0].startswith("at t = 0.05 s (step 0.001 s): instance 'b'" if fault != "nan" else
                                  "simulation diverged at t = 0.051 s: b.x = nan"), compiled[0]


class Failing:
    """A signal that raises from ``at`` on (a program's own, say, that runs out of data)."""

    def __init__(self, at: float) -> None:
        self.at = at

    def value(self, t: float) -> float:
        if t >= self.at:
            raise ValueError(f"no value at t = {t:g}")
        return 0.5

    def derivative(self, t: float) -> float:
        return 0.0


@pytest.mark.parametrize("where", ["source", "perturbation"])
def test_a_signal_that_raises_mid_block_raises_where_the_python_path_raises_it(faulty_pair, python_path, where):
    """The compiled loop evaluates a block's signals before it steps: it steps up to the last step that has
    them, and the Python path takes the next one, which raises."""
    def run():
        system = faulty_pair("none")
        if where == "source":
            system = dataclasses.replace(system, sources=(Source("drive", VariableRef("a", "u"), Failing(0.0405)),))
        else:
            system = dataclasses.replace(system, connections=(
                Connection(VariableRef("a", "x"), VariableRef("b", "u"), perturbation=Failing(0.0405)),))
        recorder = RecordingObserver()
        with Execution(system, 1e-3, make_algorithm("gauss-seidel"), observers=[recorder]) as ex:
            with pytest.raises(ValueError) as raised:
                ex.run_until(1.0)
            return str(raised.value), recorder.to_dataframe(), ex.tick, ex.stepping

    python, compiled = both(python_path, run)
    assert (python[0], python[2]) == (compiled[0], compiled[2])
    assert python[1].equals(compiled[1]) and len(compiled[1]) == {"source": 41, "perturbation": 42}[where]
    assert compiled[3] == "compiled"


def test_a_stop_asked_for_from_another_thread_ends_the_block_before_the_next_step(fmu_dir, python_path,
                                                                                   monkeypatch):
    """A stop asked for while a block runs ends it before its next step, not at the block's end.  A stop that
    comes between two blocks (while Python prepares the next, a few per cent of the time) proves nothing about
    that: such a trial is run again."""
    monkeypatch.setattr(steps, "BLOCK_SECONDS", 1e9)       # blocks of 8, 16, ..., 512, 512, ... steps
    sizes = [min(steps.BLOCK_STEPS, steps.FIRST_BLOCK_STEPS * 2 ** k) for k in range(120)]
    block_ends = set(itertools.accumulate(sizes))
    loop, stopped_on_entry = library.step_block(), []

    def watched(*args):
        stopped_on_entry.append(ex.stop_requested is not None)
        loop(*args)

    monkeypatch.setattr(library, "step_block", lambda: watched)
    for delay in (0.3, 0.37, 0.41, 0.33, 0.45):
        recorder = RecordingObserver()
        with xy_execution(fmu_dir, observers=[recorder]) as ex:
            timer = threading.Timer(delay, ex.request_stop, args=("asked",))
            timer.start()
            with pytest.raises(RunInterrupted, match=r"^asked at t = "):
                ex.run_until(10.0)
            timer.join()
            stopped = ex.tick
            assert 0 < stopped < 50_000 and ex.compiled_refusal is None
            rows = recorder.to_dataframe()
            assert len(rows) == stopped + 1                # every step taken was communicated, and no other
            assert ex.get("stage.x.position") == rows["stage.x.position"].iloc[-1]    # and not stepped since
        if not stopped_on_entry[-1]:                       # asked for while the last block ran
            break
    assert not stopped_on_entry[-1], "every stop came between two blocks"
    assert stopped not in block_ends                       # the loop looks at the stop before every step
    python_path(True)
    reference = RecordingObserver()
    with xy_execution(fmu_dir, observers=[reference]) as ex:
        ex.run_until(stopped * ex.step_size)
        assert ex.tick == stopped
    assert reference.to_dataframe().equals(rows)


def test_ctrl_c_in_process_stops_a_compiled_run_at_a_step_boundary(fmu_dir, monkeypatch):
    """``simulate``'s SIGINT handler runs inside the FMUs' Python, in the middle of a block: the loop sees the
    stop before its next step, and the run is partial with every step it took.  The signal comes 0.2 s after the
    first block's rows (a fixed 0.4 s from the start came before the first step once, in a loaded suite)."""
    scenario = load_scenario(SCENARIOS / "paper_circle.yaml")
    stepping, observe_rows = threading.Event(), RecordingObserver.observe_rows

    def observed(self, *args, **kwargs):
        stepping.set()
        return observe_rows(self, *args, **kwargs)

    def interrupt() -> None:
        if stepping.wait(60):
            time.sleep(0.2)
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(RecordingObserver, "observe_rows", observed)
    timer = threading.Thread(target=interrupt)
    timer.start()
    result = simulate(scenario, fmu_dir)
    timer.join()
    rows = result.series.to_dataframe()
    assert result.status == "partial" and "interrupted" in result.reason, result.reason
    assert 1 < len(rows) < 50_001 and result.details["stepping"] == "compiled"
    assert rows["time"].iloc[-1] == pytest.approx((len(rows) - 1) * scenario.step, abs=1e-12)


def test_a_keyboard_interrupt_as_a_block_returns_loses_nothing(fmu_dir, tmp_path, monkeypatch):
    """With native FMUs no Python runs inside a block, so a pending KeyboardInterrupt is raised as the loop
    returns: the execution still catches up with every step the FMUs took (the rows counted, the tick where the
    FMUs are), and the file keeps every row.  Here the third block's return raises it."""
    loop, calls = library.step_block(), []

    def interrupted_on_return(*args):
        loop(*args)
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt

    monkeypatch.setattr(library, "step_block", lambda: interrupted_on_return)
    monkeypatch.setattr(steps, "BLOCK_SECONDS", 1e9)       # blocks of 8, 16, 32, ... steps
    block = BlockRecorder(tmp_path / "rows.block")
    with xy_execution(fmu_dir, observers=[block]) as ex:
        with pytest.raises(KeyboardInterrupt):
            ex.run_until(1.0)
        written = RecordedBlock(block.path)                # the rows the loop counted in the file's header
        assert ex.tick == 8 + 16 + 32 and written.rows == block.rows == ex.tick + 1
        assert ex.get("stage.x.position") == written.to_dataframe()["stage.x.position"].iloc[-1]
    assert RecordedBlock(block.path).rows == ex.tick + 1                   # finish kept every row


def test_the_compiled_loop_writes_across_a_window_smaller_than_a_window_into_the_block_file(fmu_dir, tmp_path,
                                                                                           python_path):
    """A block file reserved for fewer rows than a window (3 expected): the first window is that small, and the
    loop writes on through ``row_window`` as it grows (about 4500 rows), each row as the Python path records it."""
    def rows(name: str):
        block = BlockRecorder(tmp_path / f"{name}.block", expected_rows=3)
        with xy_execution(fmu_dir, observers=[block]) as ex:
            ex.run_until(0.9)
        return ex.stepping, RecordedBlock(block.path).to_dataframe()

    (python, expected), (compiled, written) = both(python_path, lambda: rows(str(len(list(tmp_path.iterdir())))))
    assert python.startswith("python") and compiled == "compiled" and len(written) == 4501
    assert written.equals(expected)


def test_what_keeps_an_execution_on_the_python_path_is_named(fmu_dir, faulty_pair, tmp_path):
    def refusal(**kwargs) -> str | None:
        with xy_execution(fmu_dir, **kwargs) as ex:
            ex.run_until(2e-4)
            return ex.compiled_refusal

    assert refusal() is None
    assert refusal(manipulators=[_Nothing()]) == "the manipulator _Nothing acts in Python (it gives no compiled_changes)"
    assert refusal(manipulators=[_Declared()]) is None                       # it says what it does: compiled
    assert refusal(observers=[_Own()]) == "an observer of the program's own (it may act on each row as it comes)"
    assert refusal(observers=[_Own(), _Blocks()]).startswith("an observer of the program's own")
    assert refusal(observers=[_Blocks()]) is None                            # it takes rows a block at a time
    assert refusal(observers=[OutputInterval(_Own(), 1e-3)]).startswith("an observer of the program's own")
    assert refusal(algorithm=_OwnSteps()) == ("the algorithm _OwnSteps takes steps of its own (it gives no "
                                              "block_stepping)")
    assert refusal(algorithm=_OtherOrder()) is None                          # a subclass that steps as its base
    control = StepControl(rtol=1e-3, atol=1e-3, min_step=2e-4, max_step=4e-4)
    with Execution(build_system(load_scenario(SCENARIOS / "paper_circle.yaml"), fmu_dir), control.tick,
                   ErrorControlled(GaussSeidel(), control)) as ex:
        ex.run_until(2e-3)
        assert ex.compiled_refusal == "error-controlled steps are chosen one at a time, each from the last"
    assert refusal(observers=[CsvStreamObserver(tmp_path / "rows.csv")]).startswith("an observer of the program's")
    assert refusal(observers=[OutputInterval(RecordingObserver(), 1e-3), LastValueObserver()]) is None
    heartbeat = Heartbeat()
    logged = FmuLoader(heartbeat, FmuLog(tmp_path / "fmu.log", heartbeat, calls=True))
    assert "no FMI functions to call directly" in refusal(loader=logged)
    multirate = load_scenario(SCENARIOS / "circle_multirate.yaml")
    with Execution(build_system(multirate, fmu_dir), multirate.step, make_algorithm(multirate.coupling)) as ex:
        ex.run_until(8e-4)
        assert ex.compiled_refusal == "an instance steps on a step of its own"
    linear = dataclasses.replace(faulty_pair("none"), connections=(
        Connection(VariableRef("a", "x"), VariableRef("b", "u"), approximation=1),))
    with Execution(linear, 1e-3, make_algorithm("jacobi")) as ex:
        ex.run_until(0.01)
        assert "approximated over the step" in ex.compiled_refusal


class _Own:
    """An observer that could act on each row (stop the run, read the execution)."""

    def start(self, columns): pass
    def observe(self, time, values): pass
    def finish(self): pass


class _Nothing:
    def bind(self, host): pass
    def initialize(self, host): pass
    def step(self, host, tick): pass
    def save(self): pass
    def restore(self, state): pass


class _Declared(_Nothing):
    """A manipulator that declares what it does (nothing), as the compiled loop can do it."""

    def compiled_changes(self):
        return CompiledChanges()


class _Blocks(_Own):
    def observe_rows(self, times, rows): pass


class _OwnSteps(GaussSeidel):
    """Steps as Gauss-Seidel does, but by a step of its own: the compiled loop cannot know that."""

    def step(self, host, tick, ticks):
        return super().step(host, tick, ticks)


class _OtherOrder(GaussSeidel):
    def __init__(self):
        super().__init__(["stage", "controller_y", "controller_x"])


def cosim_run(scenario: Path, out: Path, switch: str, *options: str) -> tuple[int, bytes, str]:
    """``cosim run`` with the compiled loop on ("1") or off ("0"): its exit code, timeseries.csv, run.json's
    stepping (None where the worker died before it could say)."""
    done = subprocess.run([sys.executable, "-m", "cosim", "run", str(scenario), "--no-figures", "--out", str(out),
                           *options], env={**os.environ, library.SWITCH: switch}, capture_output=True, cwd=REPO)
    return done.returncode, (out / "timeseries.csv").read_bytes(), json.loads((out / "run.json").read_text()).get("stepping")


@pytest.mark.slow
def test_a_worker_writes_the_same_files_through_the_block_recorder(tmp_path, fmu_dir):
    """``cosim run``: the supervised worker's rows go from C straight into its block file."""
    python, compiled = (cosim_run(SCENARIOS / "paper_circle.yaml", tmp_path / s, s, "--duration", "0.9",
                                  "--fmu-dir", str(fmu_dir)) for s in ("0", "1"))
    assert python[:2] == compiled[:2] and compiled[0] == 0
    assert (python[2], compiled[2]) == (f"python ({library.SWITCH}=0)", "compiled")
    assert compiled[1].count(b"\n") == 4502                # 4501 rows and the header: a window (4096 rows) moved


@pytest.mark.slow
def test_a_crashed_worker_keeps_every_row_the_compiled_loop_wrote_behind_an_output_interval(tmp_path, faulty_fmu):
    """The interval's thinning is done in C, so the rows still go straight into the file, each counted as it is
    written: an FMU that segfaults in the middle of a block loses none."""
    scenario = tmp_path / "crash.yaml"
    scenario.write_text(f"name: crash\nduration: 1.0\nstep: 1.0e-3\noutput_interval: 2.0e-3\nsystem:\n  instances:\n"
                        f"    - {{name: f, fmu: {faulty_fmu}, parameters: {{fault: segfault, fault_time: 0.5}}}}\n"
                        f"record: [f.x]\n")
    python, compiled = (cosim_run(scenario, tmp_path / s, s) for s in ("0", "1"))
    assert python[:2] == compiled[:2] and compiled[0] == 3
    assert compiled[1].count(b"\n") == 252                 # t = 0, 0.002, ..., 0.5, and the header
