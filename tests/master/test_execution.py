"""master/execution.py on mock instances: the lifecycle, time, the step-wise API, rollback, divergence."""
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.errors import CosimError, SimulationDiverged
from cosim.master.algorithms.fixed_step import GaussSeidel, Jacobi
from cosim.master.execution import Execution
from cosim.master.observers import CsvStreamObserver, LastValueObserver, RecordingObserver
from cosim.master.system_spec import Connection, InstanceSpec, Source, SystemSpec, VariableRef
from cosim.models.signals import Constant

from .mock_instance import INTEGRATOR, MockFactory, MockModel, mock_execution, oscillator


def run(system, base, algorithm, duration, **options) -> pd.DataFrame:
    recorder = RecordingObserver()
    with mock_execution(system, base, algorithm, stop_time=duration, observers=[recorder], **options) as ex:
        ex.run_until(duration)
    return recorder.to_dataframe()


def test_recorded_times_are_exact_tick_products():
    frame = run(oscillator(), 1e-3, Jacobi(), 3.0)
    assert np.array_equal(frame["time"].to_numpy(), np.arange(3001) * 1e-3)


def test_the_lifecycle_runs_in_fmi_order_and_closing_closes_every_instance_and_the_factory():
    factory = MockFactory([INTEGRATOR])
    recorder = RecordingObserver()
    with Execution(oscillator(), 0.1, Jacobi(), stop_time=1.0, observers=[recorder], instance_factory=factory) as ex:
        ex.run_until(0.5)
        p = factory.opened["p"]
        assert p.calls == ["instantiate", "set_values gain, x_start", "setup", "enter_initialization_mode",
                           "exit_initialization_mode"]
        assert [round(s.time, 12) for s in p.steps] == [0.0, 0.1, 0.2, 0.3, 0.4]
    assert factory.closed and all(i.closed for i in factory.opened.values())
    assert len(recorder.to_dataframe()) == 6


def test_initialization_settles_a_chain_of_direct_feedthrough_before_the_first_point():
    """source 2 -> a.u; a.y -> b.u; b.y -> c.u, each y = 3 u: the first recorded point is already settled
    (a chain of n instances takes n exchanges), and the first step is fed the settled values."""
    gain = Path("Gain.fmu")
    system = SystemSpec((InstanceSpec("c", gain, {"k": 3.0}), InstanceSpec("b", gain, {"k": 3.0}),
                         InstanceSpec("a", gain, {"k": 3.0})),
                        (Connection(VariableRef("a", "y"), VariableRef("b", "u")),
                         Connection(VariableRef("b", "y"), VariableRef("c", "u"))),
                        (Source("two", VariableRef("a", "u"), Constant(2.0)),))
    frame = run(system, 0.1, Jacobi(), 0.1, record=[VariableRef("c", "y")])
    assert list(frame[["a.y", "b.y", "c.y"]].iloc[0]) == [6.0, 18.0, 54.0]


def test_a_failure_in_initialization_closes_what_was_opened():
    factory = MockFactory([INTEGRATOR])
    system = SystemSpec(oscillator().instances, (Connection(VariableRef("p", "u"), VariableRef("v", "u")),), ())
    with pytest.raises(CosimError, match=r"connection source p\.u: variable has causality 'input', expected 'output'"):
        with Execution(system, 0.1, Jacobi(), instance_factory=factory):
            pass
    assert factory.closed


@pytest.mark.parametrize("system, message", [
    (SystemSpec(oscillator().instances, oscillator().connections,
                (Source("extra", VariableRef("p", "u"), Constant(1.0)),)),
     r"input p\.u has two sources: connection from v\.x and source 'extra'"),
    (SystemSpec(oscillator().instances, (Connection(VariableRef("w", "x"), VariableRef("p", "u")),), ()),
     r"no instance named 'w' \(instances: p, v\)"),
    (SystemSpec(oscillator().instances, (Connection(VariableRef("v", "xx"), VariableRef("p", "u")),), ()),
     r"has no variable 'xx'; did you mean x"),
    (SystemSpec(oscillator().instances, oscillator().connections,
                (Source("start", VariableRef("p", "x_start"), Constant(1.0)),)),
     r"source 'start' to p\.x_start: variable has causality 'parameter' and variability 'fixed'; a source feeds "
     r"an input or a tunable parameter"),
    (SystemSpec(oscillator().instances, oscillator().connections,
                (Source("out", VariableRef("p", "x"), Constant(1.0)),)),
     r"source 'out' to p\.x: variable has causality 'output'"),
])
def test_names_are_checked_before_anything_is_instantiated(system, message):
    with pytest.raises(CosimError, match=message):
        with mock_execution(system, 0.1, Jacobi()):
            pass


def test_a_mistyped_or_misplaced_name_offers_the_close_names_that_would_fit():
    tank = MockModel("Tank", inputs=("level_set",), outputs={"level": ()}, parameters={"gain": 1.0},
                     advance=lambda values, t, h: None)
    system = SystemSpec((InstanceSpec("tank", Path("Tank.fmu"), {}),), (),
                        (Source("set", VariableRef("tank", "level"), Constant(1.0)),))
    with pytest.raises(CosimError) as refused:
        mock_execution(system, 0.1, Jacobi(), models=[tank]).initialize()
    assert str(refused.value) == ("source 'set' to tank.level: variable has causality 'output' and variability "
                                  "'continuous'; a source feeds an input or a tunable parameter; did you mean "
                                  "level_set?")
    with mock_execution(oscillator(), 0.1, Jacobi(), stop_time=1.0) as ex:
        with pytest.raises(CosimError, match=r"^variable pp\.u: no instance named 'pp' \(instances: p, v\); "
                                             r"did you mean p\?$"):
            ex.get("pp.u")
        with pytest.raises(CosimError, match=r"^p\.uu is not a pinned input; did you mean u\?$"):
            ex.release("p.uu")
        with pytest.raises(CosimError, match=r"^p\.uu is not an input that the master feeds; did you mean u\?$"):
            ex.input_position(VariableRef("p", "uu"))
        with pytest.raises(CosimError, match=r"^p\.x_start: variable has causality 'parameter' and variability "
                                             r"'fixed'; between steps only an input or a tunable parameter can be "
                                             r"set$"):
            ex.set("p.x_start", 2.0)
        with pytest.raises(CosimError, match=r"^p\.x: variable has causality 'output' .* can be set$"):
            ex.set("p.x", 2.0)


def test_a_non_integer_ratio_is_refused_with_the_instance_and_the_ratio():
    with pytest.raises(CosimError, match=r"instance 'v': step 0.00025 s is not a whole number .*ratio 2\.5"):
        mock_execution(oscillator(v_step=2.5e-4), 1e-4, Jacobi())


def test_step_by_step_read_pin_release_and_observers(tmp_path: Path):
    last, stream = LastValueObserver(), CsvStreamObserver(tmp_path / "stream.csv", flush_every=7)
    with mock_execution(oscillator(), 0.01, Jacobi(), stop_time=1.0, observers=[last, stream]) as ex:
        assert ex.step() == 0.01 and ex.time == 0.01
        ex.run_until(0.1)
        assert last.time == pytest.approx(0.1) and last.values["p.x"] == ex.get("p.x")
        assert (tmp_path / "stream.csv.partial").exists() and not (tmp_path / "stream.csv").exists()
        ex.set("p.u", 0.0)                      # pin p's input: p holds still
        held = ex.get("p.x")
        ex.run_until(0.2)
        assert ex.get("p.x") == held and ex.get(VariableRef("p", "u")) == 0.0
        ex.release("p.u")
        ex.run_until(0.3)
        assert ex.get("p.x") != held
        with pytest.raises(CosimError, match="not a pinned input"):
            ex.release("p.u")
        with pytest.raises(CosimError, match="no variable 'q'"):
            ex.get("p.q")
        ex.set("p.gain", 0.0)                   # not an input: a parameter, set now
        assert ex.get("p.gain") == 0.0
    frame = pd.read_csv(tmp_path / "stream.csv")
    assert len(frame) == 31 and frame["time"].iloc[-1] == pytest.approx(0.3)
    assert frame["p.x"].iloc[-1] == last.values["p.x"]


def test_restore_rolls_back_instances_histories_and_pins_exactly():
    with mock_execution(oscillator(order=1), 0.01, GaussSeidel(), stop_time=1.0) as ex:
        ex.run_until(0.2)
        ex.set("v.u", 0.5)
        snapshot = ex.save()
        ex.run_until(0.4)
        first = ex.newest_outputs().copy()
        ex.release("v.u")
        ex.restore(snapshot)
        assert ex.time == pytest.approx(0.2)
        ex.run_until(0.4)                        # the pin is back: the same values as the first time
        assert np.array_equal(ex.newest_outputs(), first)
        assert all(i.live_states == 1 for i in ex.instances.values())
        ex.free(snapshot)
        assert all(i.live_states == 0 for i in ex.instances.values())


def test_divergence_stops_the_run_naming_the_time_and_the_signal():
    system = SystemSpec(oscillator().instances, oscillator().connections, ())
    with mock_execution(system, 0.5, Jacobi(), stop_time=100.0, divergence_limit=1.5) as ex:
        with pytest.raises(SimulationDiverged, match=r"diverged at t = .*: [pv]\.x = .*1\.5"):
            ex.run_until(100.0)


@pytest.mark.parametrize("limit, diverges", [(float("inf"), False), (1.7e308, True)])
def test_values_whose_sum_overflows_diverge_only_beyond_the_limit(limit, diverges):
    """The check looks at the values' sum, minimum and maximum at once: a sum that overflows while every value is
    within the limit is no divergence; a value beyond it is one."""
    fmu = Path("Integrator.fmu")
    system = SystemSpec(tuple(InstanceSpec(name, fmu, {"x_start": 1.75e308}) for name in ("p", "q")), (), ())
    if diverges:
        with pytest.raises(SimulationDiverged, match=r"at t = 0 s: p\.x = 1\.75e\+308"):
            run(system, 0.1, Jacobi(), 0.2, record=[VariableRef("p", "x")], divergence_limit=limit)
    else:
        frame = run(system, 0.1, Jacobi(), 0.2, record=[VariableRef(n, "x") for n in ("p", "q")],
                    divergence_limit=limit)
        assert len(frame) == 3 and (frame[["p.x", "q.x"]] == 1.75e308).all().all()


def test_a_multi_rate_run_advances_one_tick_at_a_time():
    with mock_execution(oscillator(v_step=0.02), 0.01, Jacobi(), stop_time=1.0) as ex:
        with pytest.raises(CosimError, match="advance one base tick at a time"):
            ex.advance(2)


def test_a_variable_that_is_recorded_gets_a_column():
    system = SystemSpec((InstanceSpec("p", Path("Integrator.fmu"), {"x_start": 2.0}),), (), ())
    frame = run(system, 0.1, Jacobi(), 0.2, record=[VariableRef("p", "x")])
    assert list(frame.columns) == ["time", "p.x"] and list(frame["p.x"]) == [2.0, 2.0, 2.0]


def test_a_recorded_variable_that_is_already_a_column_is_recorded_once():
    frame = run(oscillator(), 0.1, Jacobi(), 0.2, record=[VariableRef("p", "x"), VariableRef("p", "u"),
                                                          VariableRef("p", "u")])
    assert list(frame.columns) == ["time", "p.x", "v.x", "p.u"]
