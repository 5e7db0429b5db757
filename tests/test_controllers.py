"""The PID controller FMU beside the adaptive fuzzy one, and measurement noise: FMU, model and master agree."""
from __future__ import annotations

import textwrap

import numpy as np
import pytest
from conftest import SCENARIOS
from fmpy import simulate_fmu

from cosim.fmu_build import fmu_path
from cosim.models import pid
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides
from cosim.scenario.sweep_cases import load_cases
from cosim.studies.compare import compare
from cosim.xy.monolithic import SolverSettings

PID_CIRCLE = """
duration: 1.0
step: 2.0e-4
controller: {kind: pid, kp: 100, ki: 500, kd: 4}
contour: {kind: circle, radius: 1, angular_speed: 1}
disturbances:
  x: {kind: constant, value: 10}
  y: {kind: constant, value: 10}
"""

#: the monolithic reference's solver, 100x looser than its default (rtol 1e-10): the positions move by at most
#: 1.7e-9 (measured, the noisy case), five orders of magnitude below the errors asserted (1.2e-4 and 1.2e-3
#: against 1.5e-3; the orders unchanged to six digits), and compare's check solve, 100x looser again, still
#: trusts the whole run (at 1e-6 it would not).  The noise's breakpoint every millisecond restarts the solver
#: hundreds of times: at 1e-10 the references took 2.5x as long
REFERENCE = SolverSettings(rtol=1e-8, atol=1e-10)


def test_the_pid_fmu_runs_alone_and_integrates_the_error_exactly(fmu_dir):
    table = np.array([(0.0, 1.0, 0.5, 0.2, 0.1)], dtype=[("time", float), ("reference_position", float),
                      ("reference_velocity", float), ("position", float), ("velocity", float)])
    result = simulate_fmu(str(fmu_path("PidController", fmu_dir)), stop_time=0.01, step_size=1e-3,
                          output_interval=1e-3, input=table, output=["i_q", "integral"],
                          start_values={"kp": 2.0, "ki": 3.0, "kd": 5.0})
    t = result["time"]
    assert result["integral"] == pytest.approx(0.8 * t, rel=1e-12, abs=1e-15)
    expected = [pid.command(pid.PidParameters(2.0, 3.0, 5.0), (0.8, 0.4), 0.8 * s) for s in t]
    assert result["i_q"] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("extra, bound", [
    ("", 1.5e-3),                                                                         # measured 1.2e-3
    ("measurement_noise:\n  x: {kind: noise, std: 1.0e-3, sample_time: 1.0e-3, seed: 1}\n", 1.5e-3),
])
@pytest.mark.slow
def test_pid_co_simulation_converges_to_the_monolithic_model(fmu_dir, tmp_path, extra, bound):
    path = tmp_path / "pid.yaml"
    path.write_text(textwrap.dedent(PID_CIRCLE) + extra)
    scenario = with_overrides(load_scenario(path), duration=0.5)
    comparison = compare(scenario, [2e-4, 1e-4], ["gauss-seidel"], fmu_dir, settings=REFERENCE)
    coarse, fine = comparison.cases
    for signal in ("stage.x.position", "stage.y.position"):
        assert 0.9 < fine.order[signal] < 1.1
        assert fine.errors[signal][0] < bound


@pytest.mark.slow
def test_measurement_noise_reaches_the_controller_in_both(fmu_dir, tmp_path):
    """The stage's response to the noise matches (correlation 0.9996 measured).  The command itself is compared
    less well: at each noise sample's edge the co-simulated controller still holds the previous sample for a step."""
    from cosim.runs.cosimulation import simulate
    from cosim.runs.monolithic_run import simulate_monolithic

    quiet, noisy = tmp_path / "quiet.yaml", tmp_path / "noisy.yaml"
    quiet.write_text(textwrap.dedent(PID_CIRCLE))
    noisy.write_text(textwrap.dedent(PID_CIRCLE) + "measurement_noise:\n  x: {kind: noise, std: 1.0e-2, sample_time: 1.0e-3}\n")
    runs = {}
    for name, path in (("quiet", quiet), ("noisy", noisy)):
        scenario = with_overrides(load_scenario(path), duration=0.2)
        runs[name] = (simulate(scenario, fmu_dir).results, simulate_monolithic(scenario, REFERENCE).results)
    effect = {}
    for k, model in enumerate(("cosim", "mono")):
        effect[model] = (runs["noisy"][k]["stage.x.position"] - runs["quiet"][k]["stage.x.position"]).to_numpy()
    assert np.std(effect["mono"]) > 1e-4                 # the noise moves the stage
    assert np.corrcoef(effect["cosim"], effect["mono"])[0, 1] > 0.99


def test_the_pid_baseline_sweep_names_one_case_per_controller():
    cases = load_cases(SCENARIOS / "pid_vs_fuzzy.yaml")
    assert [c.name for c in cases] == ["pid_vs_fuzzy[controller=adaptive_fuzzy]", "pid_vs_fuzzy[controller=pid]"]
    assert [c.xy.controller_kind for c in cases] == ["adaptive_fuzzy", "pid"]
