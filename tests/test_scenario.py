"""Scenario files: the shipped ones load with their stated choices; bad ones get clear errors."""
from __future__ import annotations

import math
import textwrap

import pytest
import warm_command
from conftest import SCENARIOS

from cosim.errors import ScenarioError
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides

MINIMAL = """
duration: 1.0
step: 1.0e-3
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 2, angular_frequency: 3, phase: 0.5, offset: 0.1}
"""


def _write(tmp_path, text: str, name: str = "s.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_paper_scenario_states_the_papers_settings():
    s = load_scenario(SCENARIOS / "paper.yaml")
    assert (s.duration, s.step, s.coupling) == (10.0, 2e-4, "gauss-seidel")
    ctrl = s.xy.controller_parameters["x"]
    assert (ctrl["k1"], ctrl["k2"], ctrl["r"], ctrl["q11"], ctrl["q22"], ctrl["fuzzy_inputs"]) == (1, 10, 50, 50, 50, 0)
    assert ctrl["theta_start[1]"] == ctrl["theta_start[36]"] == 0.0
    assert s.xy.stage_parameters["x.position_start"] == s.xy.stage_parameters["y.position_start"] == 1.0
    for axis in "xy":
        assert s.xy.references[axis].value(0.3) == pytest.approx(math.sin(0.3))
        assert s.xy.disturbances[axis].value(5.0) == 10.0


def test_circle_contour_gives_cos_and_sin_with_derivatives():
    s = load_scenario(SCENARIOS / "paper_circle.yaml")
    t = 0.7
    assert s.xy.references["x"].value(t) == pytest.approx(math.cos(t), abs=1e-15)
    assert s.xy.references["x"].derivative(t) == pytest.approx(-math.sin(t), abs=1e-15)
    assert s.xy.references["y"].value(t) == pytest.approx(math.sin(t), abs=1e-15)
    assert s.xy.references["y"].derivative(t) == pytest.approx(math.cos(t), abs=1e-15)


def test_variants_change_only_their_setting():
    base = load_scenario(SCENARIOS / "paper_circle.yaml")
    swapped = load_scenario(SCENARIOS / "paper_circle_gains_swapped.yaml")
    error = load_scenario(SCENARIOS / "paper_circle_error_inputs.yaml")
    assert (swapped.xy.controller_parameters["y"]["k1"], swapped.xy.controller_parameters["y"]["k2"]) == (10, 1)
    assert error.xy.controller_parameters["x"]["fuzzy_inputs"] == 1
    for variant in (swapped, error):
        assert variant.xy.stage_parameters == base.xy.stage_parameters
        assert (variant.step, variant.duration, variant.coupling) == (base.step, base.duration, base.coupling)


def test_sine_cosine_with_all_parameters(tmp_path):
    s = load_scenario(_write(tmp_path, MINIMAL))
    y = s.xy.references["y"]
    assert y.value(0.2) == pytest.approx(0.1 + 2 * math.cos(0.6 + 0.5))
    assert y.derivative(0.2) == pytest.approx(-6 * math.sin(0.6 + 0.5))
    assert s.xy.disturbances["x"].value(3.0) == 0.0


def test_axis_overrides_and_step_disturbance(tmp_path):
    s = load_scenario(_write(tmp_path, MINIMAL + """
stage: {Fc: 0.2, y: {Fc: 0.3, J: 0.004}}
controller: {r: 40, x: {r: 30}}
disturbances:
  y: {kind: step, time: 0.5, after: 10}
"""))
    assert (s.xy.stage_parameters["x.Fc"], s.xy.stage_parameters["y.Fc"], s.xy.stage_parameters["y.J"]) == (0.2, 0.3, 0.004)
    assert (s.xy.controller_parameters["x"]["r"], s.xy.controller_parameters["y"]["r"]) == (30, 40)
    assert (s.xy.disturbances["y"].value(0.4999), s.xy.disturbances["y"].value(0.5)) == (0.0, 10.0)


@pytest.mark.parametrize("text,key,expected", [
    ("duration: [1\n", "", "invalid YAML"),
    (MINIMAL + "duration: 2.0\n", "", "duplicate key 'duration'"),
    (MINIMAL + "stepp: 1\n", "stepp", "did you mean 'step'"),
    (MINIMAL.replace("duration: 1.0", "duration: ten"), "duration", "expected a number, found a string 'ten'"),
    (MINIMAL.replace("duration: 1.0", "duration: .nan"), "duration", "expected a finite number"),
    (MINIMAL.replace("step: 1.0e-3", "step: -1.0e-3"), "step", "expected a number > 0"),
    (MINIMAL.replace("step: 1.0e-3", "step: 2.0"), "step", "longer than the duration"),
    (MINIMAL.replace("duration: 1.0\n", ""), "duration", "required key is missing"),
    (MINIMAL.replace("kind: sine", "kind: sawtooth"), "references.x.kind", "expected one of constant, step, ramp, sine"),
    (MINIMAL + "controller: {k1: 0}\n", "controller.x", "k1 must be a finite number > 0"),
    (MINIMAL + "controller: {fuzzy_inputs: errors}\n", "controller.x.fuzzy_inputs", "expected one of state, error"),
    (MINIMAL + "stage: {x: {J: 0}}\n", "stage.x", "J must be a finite number > 0"),
    (MINIMAL + "stage: {x: {Jx: 1}}\n", "stage.x.Jx", "did you mean 'J'"),
    (MINIMAL + "contour: {kind: circle, radius: 1, angular_speed: 1}\n", "references", "not both"),
    (MINIMAL + "x: !!python/object/apply:os.system ['true']\n", "", "invalid YAML"),
    ("- just\n- a list\n", "", "expected a mapping, found a list"),
])
def test_bad_scenarios_name_file_key_and_expectation(tmp_path, text, key, expected):
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.key == key
    assert str(path) in str(info.value) and expected in str(info.value)


def test_overrides_are_checked_like_the_file():
    s = load_scenario(SCENARIOS / "paper.yaml")
    with pytest.raises(ScenarioError, match="longer than the duration"):
        with_overrides(s, step=20.0)
    assert with_overrides(s, step=1e-3).step == 1e-3


def test_cli_reports_bad_input_without_traceback_and_writes_nothing(tmp_path):
    path = _write(tmp_path, MINIMAL + "stepp: 1\n")
    out = tmp_path / "out"
    proc = warm_command.run(["run", str(path), "--out", str(out)], timeout=60)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert f"error: {path}: line 7, column 1: stepp: unknown key; did you mean 'step'?" in proc.stderr
    assert not out.exists()


def test_cli_reports_a_missing_fmu(tmp_path):
    proc = warm_command.run(["run", str(SCENARIOS / "paper.yaml"),
                             "--fmu-dir", str(tmp_path), "--out", str(tmp_path / "out")], timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "FMU not found" in proc.stderr and "cosim build-fmus" in proc.stderr


def test_numbers_written_as_people_write_them_are_numbers(tmp_path):
    """PyYAML (YAML 1.1) would read 1e-3 as the string '1e-3'."""
    scenario = load_scenario(_write(tmp_path, MINIMAL.replace("step: 1.0e-3", "step: 1e-3") + "divergence_limit: 2E+6\n"))
    assert scenario.step == 1e-3 and scenario.divergence_limit == 2e6


def test_master_settings_are_read_and_checked(tmp_path):
    text = MINIMAL + textwrap.dedent("""
        instance_steps: {controller_x: 2e-3, controller_y: 2e-3}
        approximation: {default: linear, stage.x.i_q: quadratic}
    """)
    scenario = load_scenario(_write(tmp_path, text))
    assert scenario.xy.instance_steps == {"controller_x": 2e-3, "controller_y": 2e-3}
    assert scenario.xy.approximation == {"default": "linear", "stage.x.i_q": "quadratic"}
    bad = _write(tmp_path, MINIMAL + "approximation: cubic\n", "bad.yaml")
    with pytest.raises(ScenarioError, match="approximation: expected one of zoh, linear, quadratic, found a string 'cubic'"):
        load_scenario(bad)


def test_cli_check_of_an_error_controlled_scenario_shows_the_step_bounds_and_the_tick_apart(fmu_dir, capsys):
    from cosim import cli

    path = SCENARIOS / "circle_error_controlled.yaml"
    assert cli.main(["check", str(path), "--fmu-dir", str(fmu_dir)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"{path}: valid; 10 s, step error-controlled, 2.5e-05 to 0.00064 s (first 2.5e-05 s), gauss-seidel"
    assert ("  stage: XYStage.fmu (model XYStage, PythonFMU 0.7.0), step error-controlled, 2.5e-05 to 0.00064 s "
            "(first 2.5e-05 s)") in lines
    assert ("  controller_x.i_q -> stage.x.i_q: zoh; Jacobi: one step of controller_x (2.5e-05 to 0.00064 s); "
            "Gauss-Seidel: one step of controller_x (2.5e-05 to 0.00064 s)") in lines
    assert "  time base: tick 1.25e-05 s (min_step / 2: every step is a whole, even number of ticks)" in lines
    assert sum("1.25e-05" in line for line in lines) == 1
    assert ("  sources' breakpoints between communication points: act at the next communication point "
            "(error-controlled steps choose their own points)") in lines


@pytest.mark.slow
def test_cli_check_validates_and_prints_the_preflight_report(fmu_dir, tmp_path):
    proc = warm_command.run(["check", str(SCENARIOS / "paper_circle.yaml"),
                             "--fmu-dir", str(fmu_dir)], timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "valid; 10 s, step 0.0002 s, gauss-seidel" in out
    assert "output i_q depends directly on: reference_position, reference_velocity, position, velocity" in out
    assert "controller_x.i_q -> stage.x.i_q: zoh; Jacobi: one step of controller_x (0.0002 s)" in out
    assert "stage.x.position -> controller_x.position: zoh; Jacobi: one step of stage (0.0002 s); " \
           "Gauss-Seidel: none (steps after its producer)" in out
    assert "gauss-seidel: yes, order stage, controller_x, controller_y" in out
    assert "error-controlled steps: yes (round trip reproduces every output exactly)" in out
    bad = _write(tmp_path, MINIMAL + "approximation: {stage.x.T_L: linear}\n")
    proc = warm_command.run(["check", str(bad), "--fmu-dir", str(fmu_dir)], timeout=120)
    assert proc.returncode == 2 and "approximation.stage.x.T_L: no connection feeds this input" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_sweep_expands_into_named_cases_each_checked(tmp_path):
    from cosim.scenario.sweep_cases import load_cases

    path = _write(tmp_path, MINIMAL + "sweep:\n  step: [1.0e-3, 5.0e-4]\n  controller.k1: [1, 10]\n")
    cases = load_cases(path)
    assert [c.name for c in cases] == ["s[step=0.001,controller.k1=1]", "s[step=0.001,controller.k1=10]",
                                       "s[step=0.0005,controller.k1=1]", "s[step=0.0005,controller.k1=10]"]
    assert [(c.step, c.xy.controller_parameters["x"]["k1"]) for c in cases] == [
        (1e-3, 1.0), (1e-3, 10.0), (5e-4, 1.0), (5e-4, 10.0)]
    with pytest.raises(ScenarioError, match="sweep: this file is a sweep of several cases"):
        load_scenario(path)
    bad = _write(tmp_path, MINIMAL + "sweep:\n  controller.k1: [1, -1]\n", "bad.yaml")
    with pytest.raises(ScenarioError, match=r"bad.yaml \(sweep case controller.k1=-1\): controller.x: k1 must be"):
        load_cases(bad)
    for text, message in (("sweep: {stepp: [1]}", "expected a dotted key path of the scenario"),
                          ("sweep: {step: []}", "sweep.step: expected a non-empty list of values"),
                          ("sweep: {step: 1.0e-3}", "sweep.step: expected a non-empty list of values")):
        with pytest.raises(ScenarioError, match=message):
            load_cases(_write(tmp_path, MINIMAL + text + "\n", "bad2.yaml"))


@pytest.mark.slow
def test_cli_runs_a_sweep_and_writes_one_table(fmu_dir, tmp_path):
    import pandas as pd

    path = _write(tmp_path, MINIMAL + "sweep:\n  controller.k2: [10, 1]\n")
    out = tmp_path / "out"
    proc = warm_command.run(["run", str(path), "--duration", "0.05", "--out", str(out),
                             "--fmu-dir", str(fmu_dir), "--no-figures"], timeout=300)
    assert proc.returncode == 0, proc.stderr
    table = pd.read_csv(out / "sweep.csv")
    assert list(table["case"]) == ["s[controller.k2=10]", "s[controller.k2=1]"]
    assert set(table["status"]) == {"complete"} and table["contour.mean"].nunique() == 2
    for case in table["case"]:
        assert (out / case / "metrics.json").is_file()


def test_a_sweep_is_checked_whole_before_any_case_runs_and_names_the_bad_case(fmu_dir, tmp_path):
    path = _write(tmp_path, MINIMAL + 'sweep:\n  parameters.controller_x.k2: [3.0, "abc"]\n')
    out = tmp_path / "out"
    proc = warm_command.run(["run", str(path), "--duration", "0.01", "--out", str(out),
                             "--fmu-dir", str(fmu_dir)], timeout=300)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "(s[parameters.controller_x.k2=abc])" in proc.stderr and "k2 is Real; expected a finite number" in proc.stderr
    assert not out.exists()


def test_sweep_cases_that_print_alike_are_numbered_and_the_table_has_the_swept_values(tmp_path):
    from cosim.runs.run_result import RunResult
    from cosim.scenario.sweep_cases import load_cases
    from cosim.studies.sweep_table import sweep_table

    path = _write(tmp_path, MINIMAL + "sweep:\n  disturbances.x: [{kind: constant, value: 0}, {kind: constant, value: 10}]\n")
    cases = load_cases(path)
    assert [c.name for c in cases] == ["s[disturbances.x=constant,#1]", "s[disturbances.x=constant,#2]"]
    results = [RunResult(c, "complete") for c in cases]
    table = sweep_table(results)
    assert list(table["disturbances.x"]) == ["constant", "constant"] and list(table["case"]) == [c.name for c in cases]


@pytest.mark.slow
def test_error_control_refusals_are_bad_input_with_nothing_written(fmu_dir, tmp_path):
    for extra, message in (
            ("instance_steps: {controller_x: 2.0e-3}\nstep_control: {rtol: 1e-3, atol: 1e-3, max_step: 1e-3}\n",
             "step_control: error-controlled steps need one communication step for all instances"),
            ("step_control: {rtol: 1e-3, atol: 1e-3, min_step: 3.0e-3, max_step: 1e-2}\n",
             "the duration 1 s must be a whole number of min_step 0.003 s")):
        path = _write(tmp_path, MINIMAL + extra)
        out = tmp_path / "out"
        proc = warm_command.run(["run", str(path), "--out", str(out),
                                 "--fmu-dir", str(fmu_dir)], timeout=300)
        assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
        assert not out.exists()


def test_instance_steps_must_be_whole_multiples_of_the_step(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text((SCENARIOS / "paper_circle.yaml").read_text() + "instance_steps: {controller_x: 3.0e-4}\n")
    with pytest.raises(ScenarioError, match=r"instance_steps.controller_x: 0.0003 s is not a whole multiple"):
        load_scenario(path)


def test_step_control_settings_are_checked_in_the_file(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text((SCENARIOS / "paper_circle.yaml").read_text() + "step_control: {rtol: 1e-3, atol: 0, max_step: 1e-3}\n")
    with pytest.raises(ScenarioError, match="step_control.atol: expected a number > 0"):
        load_scenario(path)


def test_a_scenario_is_its_run_settings_and_either_the_x_y_setup_or_a_system_of_its_own():
    from cosim.errors import CosimError
    from cosim.master.system_spec import SystemSpec
    from cosim.scenario.xy_setup import XYSetup

    built_in = load_scenario(SCENARIOS / "paper_circle.yaml")
    assert isinstance(built_in.setup, XYSetup) and built_in.own_system is None and built_in.xy is built_in.setup
    own = load_scenario(SCENARIOS / "custom_pid_system.yaml")
    assert isinstance(own.setup, SystemSpec) and own.own_system is own.setup
    with pytest.raises(CosimError, match="custom_pid_system.yaml: this needs the built-in X-Y system"):
        own.xy


def test_a_reader_names_the_file_and_the_sweep_case_it_reads_for(tmp_path):
    from cosim.scenario.reader import Reader

    reader = Reader(tmp_path / "s.yaml", {"a": {"b": "text"}}, "", case="step=0.1")
    with pytest.raises(ScenarioError) as caught:
        reader.child("a").number("b")
    assert caught.value.file == f"{tmp_path / 's.yaml'} (sweep case step=0.1)" and caught.value.key == "a.b"
    assert reader.child("a").path == tmp_path / "s.yaml" and reader.child("a").case == "step=0.1"


def test_sgn_epsilon_on_a_scenario_with_its_own_system_is_refused_not_ignored(capsys):
    from cosim import cli

    code = cli.main(["check", str(SCENARIOS / "custom_pid_system.yaml"), "--sgn-epsilon", "1e-3"])
    err = capsys.readouterr().err
    assert code == 2 and "--sgn-epsilon sets the built-in stage's friction" in err and "Traceback" not in err


def test_cosim_check_checks_every_case_of_a_sweep_file(fmu_dir, capsys):
    from cosim import cli

    code = cli.main(["check", str(SCENARIOS / "pid_vs_fuzzy.yaml"), "--fmu-dir", str(fmu_dir), "--duration", "0.01"])
    out = capsys.readouterr().out
    valid = [line for line in out.splitlines() if ": valid;" in line]
    assert code == 0 and len(valid) == 2
    assert "(pid_vs_fuzzy[controller=adaptive_fuzzy])" in valid[0] and "(pid_vs_fuzzy[controller=pid])" in valid[1]
    assert "PidController.fmu" in out and "AdaptiveFuzzyController.fmu" in out


def test_cosim_export_exports_one_case_of_a_sweep_file_by_name(fmu_dir, tmp_path, capsys):
    from cosim import cli

    base = ["export", str(SCENARIOS / "sweep_gains.yaml"), "--fmu-dir", str(fmu_dir), "--ssp", str(tmp_path / "s.ssp")]
    assert cli.main(base) == 2
    err = capsys.readouterr().err
    assert "is a sweep of 8 cases; give --case NAME, one of: sweep_gains[controller.k1=1," in err
    assert cli.main([*base, "--case", "nothing"]) == 2 and "no case 'nothing'" in capsys.readouterr().err
    assert cli.main([*base, "--case", "controller.k1=10,controller.k2=1,disturbances.x.value=1"]) == 2
    assert capsys.readouterr().err.rstrip().endswith(
        "; did you mean controller.k1=10,controller.k2=1,disturbances.x.value=10, "
        "controller.k1=10,controller.k2=10,disturbances.x.value=10, "
        "controller.k1=10,controller.k2=1,disturbances.x.value=0?")
    assert cli.main([*base, "--case", "controller.k1=10,controller.k2=1,disturbances.x.value=10"]) == 0
    assert (tmp_path / "s.ssp").is_file()


def test_a_sweep_file_loaded_as_one_scenario_says_which_commands_take_it(tmp_path):
    with pytest.raises(ScenarioError, match=r"sweep of several cases: `cosim run` runs them all, `cosim check` "
                                            r"checks each, `cosim export --case NAME` exports one"):
        load_scenario(SCENARIOS / "sweep_gains.yaml")
