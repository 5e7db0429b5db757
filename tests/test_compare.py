"""Co-simulation against the monolithic reference: order, bounds, divergence, stability, the CLI."""
from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import warm_command
from conftest import SCENARIOS

from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides
from cosim.studies.compare import CaseResult, compare, differences, observed_orders, trusted_horizon
from cosim.studies.compare_output import format_table, write_comparison
from cosim.studies.stable_step import find_stable_step

POSITIONS = ("stage.x.position", "stage.y.position")
PAPER_SCENARIOS = sorted(SCENARIOS.glob("paper*.yaml"))


@pytest.mark.slow
@pytest.mark.parametrize("coupling", ["jacobi", "gauss-seidel"])
def test_co_simulation_converges_to_the_monolithic_result_at_first_order(fmu_dir, coupling):
    """A zero-order hold on the exchanged values and the controller's explicit update of theta are both O(h).

    Observed on these steps over 0.25 s: 0.97 to 1.04 (the O(h^2) remainder is a few per cent
    at 1e-4 s).  A coupling error of another order (a lost half step: 0, a
    derivative-corrected hold: 2) would be outside [0.9, 1.1].  The largest differences come in the first
    0.25 s, while Y closes its initial gap of 1: over 1 s they are the same to 1 % (Jacobi's to every digit),
    and so are the orders (0.98 to 1.04), at four times the cost.
    """
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.25)
    comparison = compare(scenario, [2e-4, 1e-4, 5e-5], [coupling], fmu_dir)
    assert comparison.trusted_until == 0.25
    cases = sorted(comparison.cases, key=lambda c: -c.step)
    assert [c.status for c in cases] == ["complete"] * 3
    for signal in POSITIONS:
        errors = [c.errors[signal][0] for c in cases]
        assert errors[0] > errors[1] > errors[2]
        for c in cases[1:]:
            assert 0.9 < c.order[signal] < 1.1, (signal, c.step, c.order[signal])
    # The step halves, the difference halves: at 5e-5 s it is below 1.5e-4 (GS, measured 1.07e-4) or 6e-4
    # (Jacobi, measured 4.98e-4).
    assert max(cases[-1].errors[s][0] for s in POSITIONS) < (6e-4 if coupling == "jacobi" else 1.5e-4)


@pytest.mark.slow
@pytest.mark.parametrize("path", PAPER_SCENARIOS, ids=lambda p: p.stem)
def test_each_shipped_scenario_at_its_default_step_stays_within_the_stated_bound(fmu_dir, path):
    """README, "Co-simulation against the monolithic reference": over 2 s, positions within 1e-3 rad
    (measured 3.0e-4 to 5.1e-4) and every eq. 21 index within 1e-3 (measured <= 6.2e-4)."""
    scenario = with_overrides(load_scenario(path), duration=2.0)
    comparison = compare(scenario, [scenario.step], [scenario.coupling], fmu_dir)
    (case,) = comparison.cases
    assert case.status == "complete"
    assert max(case.errors[s][0] for s in POSITIONS) < 1e-3
    assert max(abs(v) for v in case.metric_deltas.values()) < 1e-3


@pytest.mark.slow
def test_a_step_past_the_stable_limit_is_reported_as_diverged_with_its_time(fmu_dir, tmp_path):
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=1.0)
    comparison = compare(scenario, [1e-3, 2e-4], ["gauss-seidel"], fmu_dir)
    diverged, fine = sorted(comparison.cases, key=lambda c: -c.step)
    assert diverged.status == "diverged" and 0.0 < diverged.diverged_at < 1.0
    assert "diverged at t =" in diverged.reason
    assert diverged.errors == {} and diverged.metric_deltas == {} and diverged.order == {}
    assert fine.status == "complete" and fine.order == {}        # no order against a diverged run
    row = comparison.table().set_index("step").loc[1e-3]
    assert row["status"] == "diverged" and math.isnan(row["max_abs[stage.x.position]"])
    assert f"diverged t={diverged.diverged_at:.4g}" in format_table(comparison)
    write_comparison(comparison, tmp_path)
    saved = json.loads((tmp_path / "comparison.json").read_text())
    assert saved["cases"][0]["status"] == "diverged" and saved["cases"][0]["diverged_at"] == diverged.diverged_at


def test_the_stable_step_bisection_brackets_the_limit(fmu_dir):
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=1.0)
    found = find_stable_step(scenario, fmu_dir, stable=2e-4, unstable=1e-3, rel_tol=0.05)
    assert found.largest_stable < found.smallest_unstable <= 1.05 * found.largest_stable / (1 - 0.05)
    assert 5.5e-4 < found.largest_stable < 8e-4            # README: about 7e-4 s under Gauss-Seidel
    assert {p.step: p.stable for p in found.probes}[found.largest_stable] is True
    for p in found.probes:                                 # consistent: stable below, unstable above
        assert p.stable == (p.step <= found.largest_stable)
        assert round(scenario.duration / p.step) * p.step == pytest.approx(scenario.duration, rel=1e-12)


@pytest.mark.slow
def test_the_bisection_widens_when_no_bracket_is_given(fmu_dir):
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=1.0, coupling="jacobi")
    found = find_stable_step(scenario, fmu_dir, stable=1e-4, unstable=None, rel_tol=0.1)
    assert found.smallest_unstable is not None and found.largest_stable < found.smallest_unstable
    assert 2.5e-4 < found.largest_stable < 4e-4            # README: about 3.3e-4 s under Jacobi


def _frame(t, **columns):
    return pd.DataFrame({"time": t, **columns})


def test_differences_are_taken_at_the_runs_points_and_up_to_the_horizon():
    t_ref = np.arange(11) * 0.1
    reference = _frame(t_ref, a=np.zeros(11))
    run = _frame(np.arange(6) * 0.2, a=np.array([0.0, 1.0, -2.0, 0.0, 0.0, 5.0]))
    assert differences(run, reference, ["a"]) == {"a": (5.0, pytest.approx(math.sqrt(30 / 6)))}
    assert differences(run, reference, ["a"], until=0.5) == {"a": (2.0, pytest.approx(math.sqrt(5 / 3)))}
    with pytest.raises(Exception, match="not computed at this run's communication points"):
        differences(_frame(np.array([0.0, 0.15]), a=np.zeros(2)), reference, ["a"])


def test_the_trusted_horizon_ends_where_the_two_reference_solves_part():
    t = np.arange(5) * 1.0
    a = _frame(t, **{s: np.zeros(5) for s in POSITIONS})
    b = _frame(t, **{POSITIONS[0]: np.array([0, 1e-9, 1e-7, 1e-3, 0]), POSITIONS[1]: np.zeros(5)})
    assert trusted_horizon(a, b, 1e-6) == 2.0
    assert trusted_horizon(a, a, 1e-6) == 4.0


def test_observed_order_uses_successive_complete_steps_of_one_coupling():
    cases = [CaseResult("jacobi", h, "complete", None, None, 0.0, {"a": (e, e)})
             for h, e in ((4e-4, 8e-3), (2e-4, 4e-3), (1e-4, 1e-3))]
    cases.insert(1, CaseResult("jacobi", 3e-4, "diverged", "x", 0.1, 0.0))
    observed_orders(cases)
    assert cases[0].order == {} and cases[2].order["a"] == pytest.approx(1.0) and cases[3].order["a"] == pytest.approx(2.0)


def _cosim(*args: str, cwd) -> subprocess.CompletedProcess:
    return warm_command.run(list(args), cwd=cwd, timeout=600)


@pytest.mark.slow
def test_cli_compare_prints_the_table_and_writes_csv_json_and_plot(fmu_dir, tmp_path):
    out = tmp_path / "cmp"
    done = _cosim("compare", str(SCENARIOS / "paper_circle.yaml"), "--duration", "0.4", "--steps", "4e-4,2e-4",
                  "--coupling", "gauss-seidel", "--fmu-dir", str(fmu_dir), "--out", str(out), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "max|dx|" in done.stdout and "trusted horizon" in done.stdout
    table = pd.read_csv(out / "comparison.csv")
    assert list(table["step"]) == [4e-4, 2e-4] and set(table["status"]) == {"complete"}
    assert table["order[stage.x.position]"].iloc[1] == pytest.approx(1.0, abs=0.15)
    saved = json.loads((out / "comparison.json").read_text())
    assert saved["reference"]["model"] == "monolithic" and saved["trusted_until"] == pytest.approx(0.4)
    assert (out / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_cli_run_monolithic_writes_the_same_files_and_columns_as_a_co_simulation(fmu_dir, tmp_path):
    args = [str(SCENARIOS / "paper_circle.yaml"), "--duration", "0.1", "--fmu-dir", str(fmu_dir)]
    mono = _cosim("run", *args, "--monolithic", "--out", str(tmp_path / "mono"), cwd=tmp_path)
    cosim = _cosim("run", *args, "--out", str(tmp_path / "cosim"), cwd=tmp_path)
    assert mono.returncode == 0 and cosim.returncode == 0, mono.stderr + cosim.stderr
    files = sorted(p.name for p in (tmp_path / "mono").iterdir())
    assert files == sorted(p.name for p in (tmp_path / "cosim").iterdir())
    a, b = (pd.read_csv(tmp_path / d / "timeseries.csv") for d in ("mono", "cosim"))
    assert list(a.columns) == list(b.columns) and np.array_equal(a["time"], b["time"])
    assert np.max(np.abs(a["stage.y.position"] - b["stage.y.position"])) < 1e-3
    run = json.loads((tmp_path / "mono" / "run.json").read_text())
    assert run["status"] == "complete" and run["model"] == "monolithic" and run["solver"]["method"] == "DOP853"


@pytest.mark.parametrize("args, message", [
    (["--steps", "2"], "longer than the duration"),
    (["--steps", "abc"], "comma-separated numbers"),
    (["--coupling", "newton"], "comma-separated list of jacobi, gauss-seidel"),
    (["--coupling", "jacobi,gauss-seidle"], "got 'jacobi,gauss-seidle'; did you mean gauss-seidel?"),
    (["--rtol", "-1"], "rtol must be > 0"),
    (["--sgn-epsilon", "-0.1"], "sgn_epsilon must be a finite number >= 0"),
    (["--trust-tolerance", "0"], "expected a finite number > 0"),
    (["--stable-step-tolerance", "1.5"], "expected a number between 0 and 1"),
])
def test_cli_compare_refuses_bad_options_without_a_traceback(tmp_path, args, message):
    done = _cosim("compare", str(SCENARIOS / "paper_circle.yaml"), "--duration", "1", *args, "--out",
                  str(tmp_path / "out"), cwd=tmp_path)
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists()


def test_a_repeated_step_runs_once(fmu_dir):
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.2)
    comparison = compare(scenario, [2e-4, 0.0002, 4e-4], ["gauss-seidel"], fmu_dir)
    assert [c.step for c in comparison.cases] == [4e-4, 2e-4]
    # first order: measured 0.92 between 4e-4 and 2e-4 s over 0.2 s (the finer step's order dips as the
    # horizon nears: see "Bursting" in the README)
    assert 0.87 < comparison.cases[1].order["stage.x.position"] < 0.97


def test_an_interrupted_run_stops_the_study_instead_of_counting_as_unstable(fmu_dir, monkeypatch):
    """The bisection's probes run here, one at a time, through simulate_or_stop."""
    import cosim.processes.supervisor as module
    from cosim.errors import RunInterrupted

    real = module.run_supervised

    def interrupted(*args, **kwargs):
        result = real(*args, **kwargs)
        result.status, result.error = "partial", RunInterrupted("interrupted by the user (SIGINT) at t = 0.1 s")
        return result

    monkeypatch.setattr(module, "run_supervised", interrupted)
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.2)
    with pytest.raises(RunInterrupted):
        find_stable_step(scenario, fmu_dir, stable=2e-4, unstable=None)


@pytest.mark.slow
def test_sigint_stops_compare_with_nothing_written(fmu_dir, tmp_path):
    """compare's cases run on the executor's processes: a signal stops them all and the study (exit 130)."""
    import signal
    import time

    process = warm_command.WarmCommand(["compare", str(SCENARIOS / "paper_circle.yaml"), "--duration", "4",
                                        "--fmu-dir", str(fmu_dir), "--out", "cmp"], cwd=tmp_path)
    children = Path(f"/proc/{process.pid}/task/{process.pid}/children")
    deadline = time.monotonic() + 60
    while not children.read_text().split():          # the study has started its worker processes
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.05)
    time.sleep(1.0)
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    assert err.endswith("error: interrupted by the user (SIGINT): the study stopped, nothing was written\n"), err
    assert not (tmp_path / "cmp").exists() and out == ""