"""The master end to end: the paper's circle scenario, divergence, overrides, the CLI."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest
import warm_command
from conftest import SCENARIOS
from test_supervised_run import wait_for_block

from cosim.errors import SimulationDiverged
from cosim.runs.cosimulation import simulate
from cosim.runs.monolithic_run import simulate_monolithic
from cosim.runs.run_files import write_results
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides
from cosim.scenario.sweep_cases import load_cases
from cosim.studies.compare import differences
from cosim.xy.names import POSITIONS


def with_custom_fmus_from(scenario, fmu_dir):
    """A scenario's own system with its FMUs taken from the session's fresh build (same file names)."""
    system = scenario.own_system
    if system is None:
        return scenario
    instances = tuple(dataclasses.replace(i, fmu=fmu_dir / i.fmu.name) for i in system.instances)
    return dataclasses.replace(scenario, setup=dataclasses.replace(system, instances=instances))


def test_a_custom_system_runs_with_its_own_names_and_no_paper_metrics(fmu_dir, tmp_path):
    scenario = with_custom_fmus_from(with_overrides(load_scenario(SCENARIOS / "custom_pid_system.yaml"), duration=1.0),
                                     fmu_dir)
    result = simulate(scenario, fmu_dir)
    assert result.status == "complete" and result.metrics is None
    frame = result.results
    assert {"plant.x.position", "pid_x.i_q", "reference.x.position", "load.x", "pid_x.integral"} <= set(frame.columns)
    error = (frame["reference.x.position"] - frame["plant.x.position"]).abs()
    assert error[frame["time"] > 0.5].max() < 0.01          # the PID tracks the sine
    assert frame["plant.y.position"].abs().max() < 1e-12     # Y is held at 0, no load
    written = {p.name for p in write_results(result, tmp_path)}
    assert written == {"timeseries.csv", "timeseries.parquet", "run.json"}


@pytest.mark.parametrize("coupling, low, high", [("jacobi", 1.5e-3, 2.6e-3), ("gauss-seidel", 2e-4, 5.2e-4)])
def test_paper_circle_runs_0_2_s_through_the_fmus_within_its_coupling_error(fmu_dir, coupling, low, high):
    """The fast loop's end-to-end run.  Against the monolithic model over 0.2 s, measured: Jacobi 2.08e-3 rad
    (one step of delay on every connection), Gauss-Seidel 4.2e-4; the bounds are 1.25x those, and Jacobi's
    floor says the coupling still is Jacobi."""
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.2, coupling=coupling)
    run = simulate(scenario, fmu_dir)
    assert run.status == "complete" and np.array_equal(run.results["time"].to_numpy(), np.arange(1001) * 2e-4)
    reference = simulate_monolithic(scenario).results
    error = max(e[0] for e in differences(run.results, reference, POSITIONS).values())
    assert low < error < high


def test_recording_a_connected_output_again_gives_one_column_not_a_traceback(fmu_dir, tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text((SCENARIOS / "paper_circle.yaml").read_text() + 'record: [stage.x.position, "controller_x.theta[1]"]\n')
    run = simulate(with_overrides(load_scenario(path), duration=0.01), fmu_dir)
    assert run.status == "complete" and run.results.columns.is_unique
    assert list(run.results.columns).count("stage.x.position") == 1 and "controller_x.theta[1]" in run.results
    assert run.metrics is not None and {p.name for p in write_results(run, tmp_path / "out")} >= {"timeseries.csv"}


@pytest.mark.slow
def test_paper_circle_runs_end_to_end_and_tracks(paper_circle_run):
    r = paper_circle_run
    assert r.status == "complete" and len(r.results) == 50_001
    e = r.results
    ex = (e["reference.x.position"] - e["stage.x.position"]).abs()
    ey = (e["reference.y.position"] - e["stage.y.position"]).abs()
    late = e["time"] >= 8.0
    # X starts on its reference (cos 0 = 1 = x(0)) and stays within 0.25 of it, within 0.15 at the end;
    # Y starts 1 away (sin 0 = 0) and its error, slow under k1 = 1, k2 = 10, falls below 0.45 by t = 8 s.
    assert ex.max() < 0.25 and ex[late].max() < 0.15
    assert ey[late].max() < 0.45 and ey[late].max() < 0.6 * ey[(e["time"] > 1) & (e["time"] < 2)].max()
    m = r.metrics
    assert m["points"]["n"] == 50_001
    assert m["contour"]["mean"] >= max(m["x"]["mean"], m["y"]["mean"])   # E = hypot(e_x, e_y)


@pytest.mark.slow
def test_time_is_exact_multiples_of_the_step(paper_circle_run):
    t = paper_circle_run.results["time"].to_numpy()
    assert np.array_equal(t, np.arange(len(t)) * 2e-4)


@pytest.mark.slow
def test_every_connected_signal_and_source_is_recorded(paper_circle_run):
    assert list(paper_circle_run.results.columns) == [
        "time", "stage.x.position", "stage.x.velocity", "stage.y.position", "stage.y.velocity",
        "controller_x.i_q", "controller_y.i_q",
        "reference.x.position", "reference.x.velocity", "disturbance.x",
        "reference.y.position", "reference.y.velocity", "disturbance.y"]
    r = paper_circle_run.results
    assert r["reference.y.velocity"].to_numpy() == pytest.approx(np.cos(r["time"].to_numpy()), abs=1e-12)


@pytest.mark.slow
def test_jacobi_and_gauss_seidel_agree_to_first_order(fmu_dir):
    """Their largest difference comes at 5.8 ms, as the loop starts: over 0.25 s it is the same as over 1 s to
    every digit (2.115e-3 and 1.021e-3, a ratio of 2.07) at a quarter of the cost."""
    base = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.25)
    diffs = []
    for h in (2e-4, 1e-4):
        runs = [simulate(with_overrides(base, step=h, coupling=c), fmu_dir).results for c in ("jacobi", "gauss-seidel")]
        diffs.append(np.abs(runs[0]["stage.y.position"].to_numpy() - runs[1]["stage.y.position"].to_numpy()).max())
    assert diffs[0] < 0.05
    assert diffs[0] / diffs[1] == pytest.approx(2.0, rel=0.25)     # the coupling error halves with the step


def test_a_diverging_run_stops_with_time_and_signal_and_keeps_its_results(fmu_dir, tmp_path):
    s = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), step=1e-3, duration=4.0)
    r = simulate(s, fmu_dir)
    assert r.status == "partial" and isinstance(r.error, SimulationDiverged)
    assert 0.0 < r.error.time < 4.0 and r.error.signal in r.results.columns
    assert r.results["time"].iloc[-1] == pytest.approx(r.error.time)
    assert f"t = {r.error.time:.6g} s" in r.reason
    write_results(r, tmp_path)
    assert json.loads((tmp_path / "run.json").read_text())["status"] == "partial"
    assert len(pd.read_csv(tmp_path / "timeseries.csv")) == len(r.results)


def test_a_parameter_override_reaches_the_fmu(fmu_dir, tmp_path):
    text = (SCENARIOS / "paper.yaml").read_text().replace("  velocity_start: 0.0\n",
                                                          "  velocity_start: 0.0\n  y: {J: 0.004}\n")
    text += "record: [stage.y.J, stage.x.J, \"controller_y.theta[8]\"]\n"
    path = tmp_path / "override.yaml"
    path.write_text(text)
    r = simulate(with_overrides(load_scenario(path), duration=0.01), fmu_dir)
    assert (r.results["stage.y.J"] == 0.004).all() and (r.results["stage.x.J"] == 2.9e-3).all()
    assert r.results["controller_y.theta[8]"].iloc[-1] != 0.0


def test_gauss_seidel_order_is_checked(fmu_dir):
    s = dataclasses.replace(load_scenario(SCENARIOS / "paper.yaml"), order=("stage", "controller_x"))
    with pytest.raises(Exception, match="must name every instance exactly once"):
        simulate(with_overrides(s, duration=0.01), fmu_dir)


@pytest.mark.slow
def test_cli_run_writes_results_and_prints_the_paper_table(fmu_dir, tmp_path):
    proc = warm_command.run(["run", str(SCENARIOS / "paper_circle.yaml"),
                             "--duration", "0.5", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path)], timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "contour" in proc.stdout and "0.0790" in proc.stdout and "0.1190" in proc.stdout
    for name in ("timeseries.csv", "metrics.json", "contour.png", "axes.png", "run.json"):
        assert (tmp_path / name).stat().st_size > 0
    assert not list(tmp_path.glob("*.tmp"))
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "complete" and set(metrics["eq21"]) >= {"x", "y", "contour"}


@pytest.mark.slow
def test_no_figures_writes_the_same_files_but_the_figures_and_its_rerun_leaves_them_out_too(fmu_dir, tmp_path):
    runs = {}
    for name, extra in (("drawn", []), ("numbers", ["--no-figures"])):
        runs[name] = tmp_path / name
        proc = warm_command.run(["run", str(SCENARIOS / "paper_circle.yaml"), "--duration", "0.02", "--quiet",
                                 "--fmu-dir", str(fmu_dir), "--out", str(runs[name]), *extra], timeout=120)
        assert proc.returncode == 0, proc.stderr
    drawn, numbers = ({p.name for p in runs[k].iterdir()} for k in ("drawn", "numbers"))
    assert drawn - numbers == {"axes.png", "contour.png"} and numbers < drawn
    for name in ("timeseries.csv", "timeseries.parquet", "metrics.json"):
        assert (runs["numbers"] / name).read_bytes() == (runs["drawn"] / name).read_bytes(), name
    assert json.loads((runs["numbers"] / "run.json").read_text())["manifest"]["options"]["no_figures"] is True
    proc = warm_command.run(["rerun", str(runs["numbers"])], timeout=120)
    assert proc.returncode == 0 and "byte-identical" in proc.stdout, proc.stderr
    assert {p.name for p in (tmp_path / "numbers.rerun").iterdir()} == numbers


@pytest.mark.slow
def test_cli_exit_code_3_for_a_diverged_run(fmu_dir, tmp_path):
    proc = warm_command.run(["run", str(SCENARIOS / "paper_circle.yaml"),
                             "--duration", "4", "--step", "1e-3", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path)],
                            timeout=120)
    assert proc.returncode == 3 and "Traceback" not in proc.stderr
    assert "PARTIAL" in proc.stderr and "diverged at t =" in proc.stderr


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_runs(fmu_dir, path):
    scenario = with_custom_fmus_from(with_overrides(load_cases(path)[0], duration=0.2), fmu_dir)
    r = simulate(scenario, fmu_dir)
    assert r.status == "complete", r.reason
    assert np.isfinite(r.results.to_numpy()).all()


@pytest.mark.slow
def test_an_interrupted_run_keeps_its_results_marked_partial(fmu_dir, tmp_path):
    import signal
    import time

    proc = warm_command.WarmCommand(["run", str(SCENARIOS / "paper_circle.yaml"),
                                     "--duration", "60", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path)])
    # SIGINT while stepping: once the worker records rows (wait_for_block), 1 s more (thousands of steps here,
    # hundreds on a loaded machine; under 2 % of the 60 s run, so still stepping).  The fixed 8 s wait it replaces
    # stepped 8 s of CPU for nothing and still depended on the load.
    wait_for_block(tmp_path, proc)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted by the user (SIGINT) at t =" in err
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["status"] == "partial" and "interrupted" in run["reason"]
    rows = pd.read_csv(tmp_path / "timeseries.csv")
    assert 1 < len(rows) < 300_001 and run["steps_recorded"] == len(rows)
