"""The master's algorithms: multi-rate, input approximation, dependency order, the step-wise API, error control.

The analytic reference is the harmonic oscillator p' = v, v' = -p split into
two integrator FMUs (tests/slaves/integrator_slave.py): p = cos t, v = -sin t.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
from conftest import REPO, SCENARIOS

from cosim.errors import CosimError, ScenarioError
from cosim.fmu_build import FmuSource, build_fmu
from cosim.master.algorithms.dependencies import find_algebraic_loop, gauss_seidel_order
from cosim.master.algorithms.fixed_step import GaussSeidel, Jacobi, make_algorithm
from cosim.master.algorithms.step_control import (
    StepControl,
    StepLog,
    check_rollback,
    run_error_controlled,
)
from cosim.master.execution import Execution
from cosim.master.history import OutputHistory, approximate, mean_weights
from cosim.master.observers import (
    CsvStreamObserver,
    LastValueObserver,
    RecordingObserver,
)
from cosim.master.system import Connection, InstanceSpec, SystemSpec, VariableRef
from cosim.master.timebase import TimeBase
from cosim.scenario.loader import load_scenario, with_overrides
from cosim.studies.compare import differences
from cosim.studies.run import simulate, simulate_monolithic, write_results
from cosim.xy.system import build_system

POSITIONS = ["stage.x.position", "stage.y.position"]


@pytest.fixture(scope="session")
def integrator_fmu(tmp_path_factory):
    return build_fmu(FmuSource("Integrator", "integrator_slave.py", REPO / "tests" / "slaves"),
                     tmp_path_factory.mktemp("integrator"))


def oscillator(fmu, order: int = 0, p_step: float | None = None, v_step: float | None = None) -> SystemSpec:
    return SystemSpec(
        (InstanceSpec("p", fmu, {"gain": 1.0, "x_start": 1.0}, p_step),
         InstanceSpec("v", fmu, {"gain": -1.0, "x_start": 0.0}, v_step)),
        (Connection(VariableRef("v", "x"), VariableRef("p", "u"), order),
         Connection(VariableRef("p", "x"), VariableRef("v", "u"), order)), ())


def run_oscillator(system: SystemSpec, base: float, coupling: str, duration: float = 2.0) -> pd.DataFrame:
    recorder = RecordingObserver()
    with Execution(system, base, make_algorithm(coupling), stop_time=duration, observers=[recorder]) as ex:
        ex.run_until(duration)
    return recorder.to_dataframe()


def oscillator_error(frame: pd.DataFrame) -> float:
    t = frame["time"].to_numpy()
    return max(np.max(np.abs(frame["p.x"] - np.cos(t))), np.max(np.abs(frame["v.x"] + np.sin(t))))


def orders(errors: list[float]) -> list[float]:
    return [math.log(a / b) / math.log(2.0) for a, b in zip(errors, errors[1:])]


# -- time ----------------------------------------------------------------------------------------
def test_time_after_a_million_steps_is_exact_and_a_running_sum_is_not():
    base = TimeBase(1e-4, start=0.25)
    running = 0.25
    for _ in range(1_000_000):
        running += 1e-4
    assert base.time(1_000_000) == 0.25 + 1_000_000 * 1e-4 == 100.25
    assert running != 100.25                       # the drift integer ticks avoid
    assert base.ticks(100.0, "duration") == 1_000_000


def test_recorded_times_are_exact_tick_products(integrator_fmu):
    frame = run_oscillator(oscillator(integrator_fmu), 1e-3, "jacobi", duration=3.0)
    assert np.array_equal(frame["time"].to_numpy(), np.arange(3001) * 1e-3)


# -- multi-rate --------------------------------------------------------------------------------
def test_multi_rate_with_every_ratio_one_reproduces_single_rate_bit_for_bit(fmu_dir):
    base = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.3)
    single = simulate(base, fmu_dir).results
    ones = dataclasses.replace(base, instance_steps={"stage": 2e-4, "controller_x": 2e-4, "controller_y": 2e-4})
    assert simulate(ones, fmu_dir).results.equals(single)


def test_a_non_integer_ratio_is_refused_with_the_instance_and_the_ratio(integrator_fmu, tmp_path):
    with pytest.raises(CosimError, match=r"instance 'v': step 0.00025 s is not a whole number .*ratio 2\.5"):
        Execution(oscillator(integrator_fmu, v_step=2.5e-4), 1e-4, Jacobi())
    path = tmp_path / "s.yaml"
    path.write_text((SCENARIOS / "paper_circle.yaml").read_text() + "instance_steps: {controller_x: 3.0e-4}\n")
    with pytest.raises(ScenarioError, match=r"instance_steps.controller_x: 0.0003 s is not a whole multiple"):
        load_scenario(path)


def test_the_slow_instance_steps_once_per_ratio_and_holds_its_output_between(integrator_fmu):
    frame = run_oscillator(oscillator(integrator_fmu, v_step=3e-3), 1e-3, "jacobi", duration=0.6)
    v = frame["v.x"].to_numpy()
    changes = np.flatnonzero(np.diff(v)) + 1            # ticks at which v's output is new
    assert np.array_equal(changes, np.arange(3, 601, 3))
    with pytest.raises(CosimError, match="not a whole number of every instance's step"):
        run_oscillator(oscillator(integrator_fmu, v_step=3e-3), 1e-3, "jacobi", duration=0.601)


@pytest.mark.parametrize("coupling, hold_order", [("jacobi", 1), ("gauss-seidel", 2)])
def test_multi_rate_convergence_and_linear_extrapolation(integrator_fmu, coupling, hold_order):
    """p at h, v at 2h: the slow v is approximated at each of p's steps.

    Jacobi with a hold is first order and linear extrapolation makes it second.
    Gauss-Seidel is second order with a hold already: v steps after p's first
    half step and so reads p at the midpoint of its own step, and p's second
    half step reads v's new value.  Compared where both have a communication
    point (every 2h): between them the recorded v is its last sample, held.
    """
    by_order = {}
    for order in (0, 1):
        by_order[order] = []
        for h in (0.01, 0.005, 0.0025):
            frame = run_oscillator(oscillator(integrator_fmu, order, v_step=2 * h), h, coupling)
            by_order[order].append(oscillator_error(frame.iloc[::2]))
    assert all(hold_order - 0.1 < p < hold_order + 0.15 for p in orders(by_order[0])), by_order
    assert all(1.85 < p < 2.15 for p in orders(by_order[1])), by_order


# -- input approximation ---------------------------------------------------------------------------
def test_approximation_weights_reproduce_polynomials_over_the_step():
    history = OutputHistory(1)
    for tick in (0, 1, 2):
        history.push(tick, np.array([3.0 + 2.0 * tick - 0.5 * tick ** 2]))
    # The mean of the quadratic over [2, 3] is exact; the line through the newest two is 5.0 + 0.5 * 0.5 * ...
    exact_mean = (3.0 * 1 + (9 - 4) - 0.5 * (27 - 8) / 3)
    assert approximate(history, np.array([0]), 2, None, 2, 1)[0] == pytest.approx(exact_mean, rel=1e-14)
    assert approximate(history, np.array([0]), 1, None, 2, 1)[0] == pytest.approx(5.0 + (5.0 - 4.5) * 0.5)
    assert approximate(history, np.array([0]), 0, None, 2, 1)[0] == 5.0
    assert approximate(history, np.array([0]), 1, 1, 1, 1)[0] == pytest.approx(4.5 + 1.5 * 0.5)  # Jacobi: up to tick 1
    assert mean_weights(np.array([0, 1]), 1, 1).sum() == pytest.approx(1.0)


@pytest.mark.parametrize("coupling", ["jacobi", "gauss-seidel"])
def test_linear_and_quadratic_extrapolation_raise_the_order_to_two(integrator_fmu, coupling):
    """Zero-order hold is first order; a held mean of the line is second order.

    The quadratic is no better here: the first step has one sample only and is
    taken with a hold, whose O(h^2) error caps the global order at 2.
    """
    errors = {order: [oscillator_error(run_oscillator(oscillator(integrator_fmu, order), h, coupling))
                      for h in (0.02, 0.01, 0.005)] for order in (0, 1, 2)}
    assert all(0.9 < p < 1.1 for p in orders(errors[0]))
    for order in (1, 2):
        assert all(1.9 < p < 2.1 for p in orders(errors[order])), (order, errors[order])
        assert errors[order][-1] < errors[0][-1] / 50


def test_linear_extrapolation_on_the_stage_loop_cuts_the_jacobi_error_against_the_monolithic_model(fmu_dir):
    """On the X-Y loop the controller integrates theta on held inputs and feeds through, so the order stays 1;
    linear extrapolation still cuts Jacobi's position error about 3.5 times (measured 1.01e-3 -> 2.89e-4)."""
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=1.0, step=1e-4,
                              coupling="jacobi")
    reference = simulate_monolithic(scenario).results
    error = {}
    for kind in ("zoh", "linear"):
        run = simulate(dataclasses.replace(scenario, approximation={"default": kind}), fmu_dir)
        error[kind] = max(e[0] for e in differences(run.results, reference, POSITIONS).values())
    assert error["linear"] < error["zoh"] / 3


# -- dependency graph --------------------------------------------------------------------------
def _c(a: str, b: str) -> Connection:
    return Connection(VariableRef(*a.split(".")), VariableRef(*b.split(".")))


def test_gauss_seidel_order_puts_producers_first_and_breaks_cycles_at_a_state_output():
    deps = {"ctrl": {"u": ["y"]}, "plant": {"y": []}, "filter": {"z": ["u"]}}
    connections = [_c("ctrl.u", "filter.u"), _c("plant.y", "ctrl.y"), _c("filter.z", "plant.u")]
    assert gauss_seidel_order(["ctrl", "filter", "plant"], connections, deps) == ("plant", "ctrl", "filter")
    chain = {"a": {"o": []}, "b": {"o": ["i"]}, "c": {"o": ["i"]}}
    assert gauss_seidel_order(["c", "b", "a"], [_c("a.o", "b.i"), _c("b.o", "c.i")], chain) == ("a", "b", "c")


def test_an_algebraic_loop_is_found_and_named_and_gauss_seidel_refuses_it():
    deps = {"a": {"y": ["u"]}, "b": {"y": ["u"]}}
    connections = [_c("a.y", "b.u"), _c("b.y", "a.u")]
    loop = find_algebraic_loop(connections, deps)
    assert loop[0] == loop[-1] and set(loop) == {"a.y", "b.u", "b.y", "a.u"}
    with pytest.raises(CosimError, match=r"algebraic loop .*a\.y.*b\.u"):
        gauss_seidel_order(["a", "b"], connections, deps)
    assert find_algebraic_loop(connections, {"a": {"y": []}, "b": {"y": ["u"]}}) is None


def test_the_built_in_system_gets_its_gauss_seidel_order_from_the_fmus(fmu_dir):
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.01)
    algorithm = GaussSeidel()
    with Execution(build_system(scenario, fmu_dir), scenario.step, algorithm, stop_time=0.01):
        assert algorithm.order == ("stage", "controller_x", "controller_y")


# -- the step-wise API ----------------------------------------------------------------------------
def test_step_by_step_read_pin_release_and_observers(integrator_fmu, tmp_path):
    last, stream = LastValueObserver(), CsvStreamObserver(tmp_path / "stream.csv", flush_every=7)
    with Execution(oscillator(integrator_fmu), 0.01, Jacobi(), stop_time=1.0, observers=[last, stream]) as ex:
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
    frame = pd.read_csv(tmp_path / "stream.csv")
    assert len(frame) == 31 and frame["time"].iloc[-1] == pytest.approx(0.3)
    assert frame["p.x"].iloc[-1] == last.values["p.x"]


def test_a_tunable_parameter_can_be_changed_between_steps(fmu_dir):
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.2)
    with Execution(build_system(scenario, fmu_dir), scenario.step, GaussSeidel(), stop_time=0.2) as ex:
        ex.run_until(0.1)
        ex.set("stage.x.Fc", 2.0)
        assert ex.get("stage.x.Fc") == 2.0
        ex.run_until(0.2)


# -- error-controlled steps ------------------------------------------------------------------------
def test_error_control_refuses_fmus_that_cannot_roll_back(integrator_fmu, monkeypatch):
    with Execution(oscillator(integrator_fmu), 0.01, Jacobi(), stop_time=1.0) as ex:
        check_rollback(ex)                                   # the real FMUs pass
        monkeypatch.setattr(ex.instances["v"], "set_state", lambda state: None)
        ex.advance(3)
        with pytest.raises(CosimError, match="round trip does not reproduce v.x"):
            check_rollback(ex)
        cs = ex.instances["p"].archive.model_description.coSimulation
        monkeypatch.setattr(cs, "canGetAndSetFMUstate", False)
        with pytest.raises(CosimError, match="p, v do\\(es\\) not declare canGetAndSetFMUstate"):
            check_rollback(ex)
    with Execution(oscillator(integrator_fmu, v_step=0.02), 0.01, Jacobi(), stop_time=1.0) as ex:
        with pytest.raises(CosimError, match="one communication step for all instances"):
            check_rollback(ex)


def test_error_control_meets_its_tolerance_with_fewer_steps_than_a_fixed_step(fmu_dir, tmp_path):
    """paper_circle, 2 s: rtol = atol = 1e-3 gives 1.5e-4 rad against the monolithic model in about
    3300 steps; fixed steps need 5e-5 s (40 000 steps) for the same (1e-4 s gives 2.6e-4)."""
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=2.0)
    control = StepControl(rtol=1e-3, atol=1e-3, min_step=2.5e-5, max_step=6.4e-4)
    run = simulate(dataclasses.replace(scenario, step_control=control), fmu_dir)
    assert run.status == "complete"
    log = run.step_log
    reference = simulate_monolithic(scenario, times=run.results["time"].to_numpy()).results
    error = max(e[0] for e in differences(run.results, reference, POSITIONS).values())
    assert error < 3e-4                              # measured 1.5e-4; the tolerance asked is local, 1e-3
    fixed = simulate(with_overrides(scenario, step=1e-4), fmu_dir)
    fixed_error = max(e[0] for e in differences(fixed.results, simulate_monolithic(with_overrides(scenario, step=1e-4)).results,
                                                POSITIONS).values())
    assert error < fixed_error                       # 1e-4 s is not enough: the equal-error step is smaller
    accepted = int(log["accepted"].sum())
    assert accepted == len(run.results) - 1 and accepted < (len(fixed.results) - 1) / 4
    assert (~log["accepted"]).sum() > 0              # some steps were rejected and rolled back
    assert log["step"].min() >= 2.5e-5 and log["step"].max() <= 6.4e-4
    times = run.results["time"].to_numpy()
    assert np.allclose(np.diff(times), log.loc[log["accepted"], "step"].to_numpy(), rtol=0, atol=1e-15)
    written = write_results(run, tmp_path)
    assert tmp_path / "steps.csv" in written
    assert pd.read_csv(tmp_path / "steps.csv").shape == log.shape


def test_step_control_settings_are_checked(tmp_path):
    with pytest.raises(ValueError, match="max_step .* smaller than min_step"):
        StepControl(rtol=1e-3, atol=1e-3, min_step=1e-3, max_step=1e-4)
    path = tmp_path / "s.yaml"
    path.write_text((SCENARIOS / "paper_circle.yaml").read_text() + "step_control: {rtol: 1e-3, atol: 0, max_step: 1e-3}\n")
    with pytest.raises(ScenarioError, match="step_control.atol: expected a number > 0"):
        load_scenario(path)


def test_the_error_controlled_oscillator_stays_within_its_tolerance(integrator_fmu):
    recorder = RecordingObserver()
    log = StepLog()
    control = StepControl(rtol=1e-4, atol=1e-4, min_step=1e-4, max_step=0.1)
    with Execution(oscillator(integrator_fmu), control.tick, GaussSeidel(), stop_time=2.0, observers=[recorder]) as ex:
        run_error_controlled(ex, control, 2.0, log)
    frame = recorder.to_dataframe()
    assert frame["time"].iloc[-1] == pytest.approx(2.0)
    assert oscillator_error(frame) < 1e-2          # the tolerance is local: measured 6.6e-3 over 2 s
    assert log.accepted == len(frame) - 1 and log.accepted < 2.0 / control.min_step / 100
    tighter = RecordingObserver()
    control = dataclasses.replace(control, rtol=1e-6, atol=1e-6)
    with Execution(oscillator(integrator_fmu), control.tick, GaussSeidel(), stop_time=2.0, observers=[tighter]) as ex:
        run_error_controlled(ex, control, 2.0, StepLog())
    assert oscillator_error(tighter.to_dataframe()) < oscillator_error(frame) / 10


def test_the_readme_step_by_step_example_runs(fmu_dir):
    text = (REPO / "README.md").read_text()
    start = text.index("### Driving an execution step by step")
    code = text[text.index("```python", start) + len("```python"):text.index("```", text.index("```python", start) + 9)]
    code = code.replace("build_system(scenario)", "build_system(scenario, FMU_DIR)").replace("print(", "(")
    namespace = {"FMU_DIR": fmu_dir}
    exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["last"].time == pytest.approx(2.0)


def test_a_refused_error_control_is_a_set_up_error_not_a_partial_run(fmu_dir, monkeypatch):
    import cosim.studies.run as run_module

    def refuse(execution):
        raise CosimError("error-controlled steps refused: a save/step/restore/step round trip does not reproduce")

    monkeypatch.setattr(run_module, "check_rollback", refuse)
    scenario = dataclasses.replace(with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.01),
                                   step_control=StepControl(rtol=1e-3, atol=1e-3, min_step=2.5e-5, max_step=6.4e-4))
    with pytest.raises(CosimError, match=r"paper_circle.yaml: error-controlled steps refused"):
        simulate(scenario, fmu_dir)
