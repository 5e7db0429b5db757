"""The master on real FMUs: the built-in X-Y system, error control against the monolithic model, the README.

The master's own units are tested on mock instances in ``tests/master/``; the
first test here shows that the mock integrator and the integrator FMU
(``tests/slaves/integrator_slave.py``) give the same numbers bit for bit, so
those tests say what the master does with FMUs.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from conftest import REPO, SCENARIOS
from master.mock_instance import mock_execution, oscillator

from cosim.errors import CosimError
from cosim.fmu_build import FmuSource, build_fmu
from cosim.master.algorithms.error_control import StepControl
from cosim.master.algorithms.fixed_step import GaussSeidel, make_algorithm
from cosim.master.execution import Execution
from cosim.master.observers import RecordingObserver
from cosim.master.system_spec import SystemSpec
from cosim.runs.cosimulation import simulate
from cosim.runs.monolithic_run import simulate_monolithic
from cosim.runs.run_files import write_results
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides
from cosim.studies.compare import differences
from cosim.xy.monolithic import SolverSettings
from cosim.xy.names import POSITIONS
from cosim.xy.xy_system import build_system

#: the monolithic references' solver, 100x looser than its default (rtol 1e-10), in half the time: the positions
#: move by at most 2e-9 (measured on 1 and 2 s of paper_circle), five orders of magnitude below the errors
#: compared here (1.5e-4 to 1e-3) and four below the narrowest margin asserted (1.5e-5)
REFERENCE = SolverSettings(rtol=1e-8, atol=1e-10)


@pytest.fixture(scope="session")
def integrator_fmu(tmp_path_factory):
    return build_fmu(FmuSource("Integrator", "integrator_slave.py", REPO / "tests" / "slaves"),
                     tmp_path_factory.mktemp("integrator"))


def on_fmu(system: SystemSpec, fmu) -> SystemSpec:
    return dataclasses.replace(system, instances=tuple(dataclasses.replace(i, fmu=fmu) for i in system.instances))


@pytest.mark.parametrize("coupling, order, v_step", [("jacobi", 0, None), ("gauss-seidel", 1, None),
                                                     ("jacobi", 1, 2e-2), ("gauss-seidel", 0, 3e-2)])
def test_the_mock_integrator_and_the_integrator_fmu_agree_bit_for_bit(integrator_fmu, coupling, order, v_step):
    frames = []
    for make in (lambda system: Execution(on_fmu(system, integrator_fmu), 1e-2, make_algorithm(coupling),
                                          stop_time=0.6, observers=[recorder]),
                 lambda system: mock_execution(system, 1e-2, make_algorithm(coupling), stop_time=0.6,
                                               observers=[recorder])):
        recorder = RecordingObserver()
        with make(oscillator(order, v_step=v_step)) as ex:
            ex.run_until(0.6)
        frames.append(recorder.to_dataframe())
    assert len(frames[0]) == 61 and frames[0].equals(frames[1])


# -- multi-rate --------------------------------------------------------------------------------
def test_multi_rate_with_every_ratio_one_reproduces_single_rate_bit_for_bit(fmu_dir):
    base = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.3)
    single = simulate(base, fmu_dir).results
    ones = base.with_xy(instance_steps={"stage": 2e-4, "controller_x": 2e-4, "controller_y": 2e-4})
    assert simulate(ones, fmu_dir).results.equals(single)


# -- input approximation ---------------------------------------------------------------------------
@pytest.mark.slow
def test_linear_extrapolation_on_the_stage_loop_cuts_the_jacobi_error_against_the_monolithic_model(fmu_dir):
    """On the X-Y loop the controller integrates theta on held inputs and feeds through, so the order stays 1;
    linear extrapolation still cuts Jacobi's position error about 3.5 times (measured 1.01e-3 -> 2.89e-4)."""
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=1.0, step=1e-4,
                              coupling="jacobi")
    reference = simulate_monolithic(scenario, REFERENCE).results
    error = {}
    for kind in ("zoh", "linear"):
        run = simulate(scenario.with_xy(approximation={"default": kind}), fmu_dir)
        error[kind] = max(e[0] for e in differences(run.results, reference, POSITIONS).values())
    assert error["linear"] < error["zoh"] / 3


# -- dependency graph --------------------------------------------------------------------------
def test_the_built_in_system_gets_its_gauss_seidel_order_from_the_fmus(fmu_dir):
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.01)
    algorithm = GaussSeidel()
    with Execution(build_system(scenario, fmu_dir), scenario.step, algorithm, stop_time=0.01):
        assert algorithm.order == ("stage", "controller_x", "controller_y")


# -- the step-wise API ----------------------------------------------------------------------------

def test_a_tunable_parameter_can_be_changed_between_steps(fmu_dir):
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.2)
    with Execution(build_system(scenario, fmu_dir), scenario.step, GaussSeidel(), stop_time=0.2) as ex:
        ex.run_until(0.1)
        ex.set("stage.x.Fc", 2.0)
        assert ex.get("stage.x.Fc") == 2.0
        ex.run_until(0.2)


# -- error-controlled steps ------------------------------------------------------------------------

@pytest.mark.slow
def test_error_control_meets_its_tolerance_with_fewer_steps_than_a_fixed_step(fmu_dir, tmp_path):
    """paper_circle, 2 s: rtol = atol = 1e-3 gives 1.5e-4 rad against the monolithic model in about
    3300 steps; fixed steps need 5e-5 s (40 000 steps) for the same (1e-4 s gives 2.6e-4)."""
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=2.0)
    control = StepControl(rtol=1e-3, atol=1e-3, min_step=2.5e-5, max_step=6.4e-4)
    run = simulate(dataclasses.replace(scenario, step_control=control), fmu_dir)
    assert run.status == "complete"
    log = run.step_log.to_dataframe()
    reference = simulate_monolithic(scenario, REFERENCE, times=run.results["time"].to_numpy()).results
    error = max(e[0] for e in differences(run.results, reference, POSITIONS).values())
    assert error < 1.53e-4 * 1.1                     # measured 1.53e-4 (10 % margin); the tolerance asked is local
    fixed = simulate(with_overrides(scenario, step=1e-4), fmu_dir)
    fixed_reference = simulate_monolithic(with_overrides(scenario, step=1e-4), REFERENCE).results
    fixed_error = max(e[0] for e in differences(fixed.results, fixed_reference, POSITIONS).values())
    assert error < fixed_error                       # 1e-4 s is not enough: the equal-error step is smaller
    accepted = int(log["accepted"].sum())
    assert accepted == len(run.results) - 1 and accepted < (len(fixed.results) - 1) / 4
    assert 15 <= (~log["accepted"]).sum() <= 30      # measured 23 rejected and rolled back
    assert (log.loc[log["accepted"] & ~log["at_min_step"], "error"] <= 1.0).all()
    assert log["step"].min() >= 2.5e-5 and log["step"].max() <= 6.4e-4
    times = run.results["time"].to_numpy()
    assert np.allclose(np.diff(times), log.loc[log["accepted"], "step"].to_numpy(), rtol=0, atol=1e-15)
    written = write_results(run, tmp_path)
    assert tmp_path / "steps.csv" in written
    assert pd.read_csv(tmp_path / "steps.csv").shape == log.shape


def test_the_readme_step_by_step_example_runs(fmu_dir):
    text = (REPO / "README.md").read_text()
    start = text.index("### Driving an execution step by step")
    code = text[text.index("```python", start) + len("```python"):text.index("```", text.index("```python", start) + 9)]
    code = code.replace("build_system(scenario)", "build_system(scenario, FMU_DIR)").replace("print(", "(")
    namespace = {"FMU_DIR": fmu_dir}
    exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["last"].time == pytest.approx(2.0)


def test_a_refused_error_control_is_a_set_up_error_not_a_partial_run(fmu_dir, monkeypatch):
    import cosim.master.algorithms.error_control as error_control

    def refuse(host, algorithm):
        raise CosimError("error-controlled steps refused: a save/step/restore/step round trip does not reproduce")

    monkeypatch.setattr(error_control, "check_rollback", refuse)
    scenario = dataclasses.replace(with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.01),
                                   step_control=StepControl(rtol=1e-3, atol=1e-3, min_step=2.5e-5, max_step=6.4e-4))
    with pytest.raises(CosimError, match=r"paper_circle.yaml: error-controlled steps refused"):
        simulate(scenario, fmu_dir)


@pytest.mark.slow
def test_the_readme_multi_rate_claims(fmu_dir):
    """README, "Multi-rate steps": circle_multirate.yaml (stage at 1e-4 s, controllers at 4e-4 s, Gauss-Seidel)
    gives the contour eq. 21 of the single-rate run (0.5833 against 0.5832); under Jacobi it diverges
    (measured at t = 0.5128 s)."""
    scenario = load_scenario(SCENARIOS / "circle_multirate.yaml")
    run = simulate(scenario, fmu_dir)
    assert run.status == "complete" and f"{run.metrics['contour']['mean']:.4f}" == "0.5833"
    jacobi = simulate(with_overrides(scenario, coupling="jacobi"), fmu_dir)
    assert jacobi.status == "partial" and "diverged at t = 0.5128 s" in jacobi.reason
