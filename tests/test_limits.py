"""scenario/limits.py: the work a scenario may ask for, the ``limits:`` section that moves the limits, and the
sizes the limits exist for (200,000 off-grid points load and schedule in seconds)."""
from __future__ import annotations

import math
import textwrap
import time

import pytest

from cosim.errors import ScenarioError
from cosim.master.algorithms import events
from cosim.scenario.limits import Limits
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides
from cosim.xy.xy_system import build_system

REFERENCES = """
references:
  x: {kind: sine, amplitude: 1, angular_frequency: 1}
  y: {kind: cosine, amplitude: 1, angular_frequency: 1}
"""


def _write(tmp_path, text: str):
    path = tmp_path / "s.yaml"
    path.write_text(textwrap.dedent(text))
    return path


def test_the_defaults_and_a_limits_section_are_carried_on_the_scenario(tmp_path):
    plain = load_scenario(_write(tmp_path, "duration: 1.0\nstep: 1.0e-3\n" + REFERENCES))
    assert plain.limits == Limits(1e7, 1e7, 1e7, 1073741824)
    raised = load_scenario(_write(tmp_path, "duration: 1.0\nstep: 1.0e-3\n" + REFERENCES +
                                  "limits: {internal_steps: 2.0e7, fmu_unpacked_bytes: 2.0e9}\n"))
    assert raised.limits == Limits(2e7, 1e7, 1e7, 2_000_000_000)
    assert isinstance(raised.limits.fmu_unpacked_bytes, int)


def test_raising_a_limit_lets_through_what_it_refuses_otherwise(tmp_path):
    text = "duration: 1.0\nstep: 1.0e-3\nstage: {max_internal_step: 1.0e-12}\n" + REFERENCES
    with pytest.raises(ScenarioError, match=r"stage.max_internal_step: .* = 1e\+12 internal steps of the stage; "
                                            r"at most 1e\+07 are allowed \(limits.internal_steps raises it\)"):
        load_scenario(_write(tmp_path, text))
    scenario = load_scenario(_write(tmp_path, text + "limits: {internal_steps: 1.0e12}\n"))
    assert scenario.xy.stage_parameters["max_internal_step"] == 1e-12


@pytest.mark.parametrize("limit, refused", [(100, True), (101, False)])
def test_a_lowered_breakpoint_limit_counts_every_row_of_a_table(tmp_path, limit, refused):
    rows = "\n".join(f"{0.001 * k + 0.0005:.4f},{k}" for k in range(101))     # 101 rows inside (0, 1), off the grid
    (tmp_path / "rows.csv").write_text("time,x\n" + rows + "\n")
    text = ("duration: 1.0\nstep: 1.0e-3\nreferences:\n  x: {kind: table, file: rows.csv, column: x}\n"
            "  y: {kind: cosine, amplitude: 1, angular_frequency: 1}\n" f"limits: {{breakpoints: {limit}}}\n")
    if refused:
        with pytest.raises(ScenarioError, match=r"line 4, column 3: references.x: the sources have 101 breakpoints "
                                                r"in the run, 101 of them here; at most 100 are allowed"):
            load_scenario(_write(tmp_path, text))
    else:
        assert len(load_scenario(_write(tmp_path, text)).xy.references["x"].times) == 101


def test_noise_samples_are_counted_per_signal_and_named_inside_a_sum(tmp_path):
    text = ("duration: 1.0\nstep: 1.0e-3\ncontour: {kind: circle, radius: 0.01, angular_speed: 1}\n"
            "disturbances:\n  y: {kind: sum, terms: [{kind: constant, value: 1},\n"
            "                      {kind: noise, std: 0.1, sample_time: 1.0e-3}]}\n")
    assert load_scenario(_write(tmp_path, text)).limits.noise_samples == 1e7
    with pytest.raises(ScenarioError, match=r"disturbances.y.terms\[1\].sample_time: duration / sample_time = "
                                            r"1 s / 0.001 s = 1e\+03 noise samples; at most 999 are allowed"):
        load_scenario(_write(tmp_path, text + "limits: {noise_samples: 999}\n"))


def test_a_longer_duration_on_the_command_line_is_checked_against_the_limits_too(tmp_path):
    scenario = load_scenario(_write(tmp_path, "duration: 1.0\nstep: 1.0e-3\nstage: {max_internal_step: 1.0e-6}\n"
                                    + REFERENCES))
    assert with_overrides(scenario, duration=10.0).duration == 10.0
    with pytest.raises(ScenarioError, match=r"\(with command-line overrides\): stage.max_internal_step: duration / "
                                            r"max_internal_step = 100 s / 1e-06 s = 1e\+08 internal steps"):
        with_overrides(scenario, duration=100.0)


def test_breakpoints_no_fixed_step_can_land_on_are_refused_with_their_key_unless_steps_are_error_controlled(
        tmp_path):
    sevenths = ", ".join(f"[{k / 7!r}, {k % 2}]" for k in range(1, 7))
    unlucky = ", ".join(f"[{1 / p!r}, {p % 3}]" for p in (47, 43, 41, 37, 31, 29, 23, 19, 17, 13, 11, 7))
    text = (f"duration: 1.0\nstep: 1.0e-3\nreferences:\n  x: {{kind: points, points: [{sevenths}]}}\n"
            f"  y:\n    kind: points\n    points: [{unlucky}]\n")
    with pytest.raises(ScenarioError, match=r"line 5, column 3: references.y: the breakpoints 0.0212766, 0.0232558, "
                                            r"0.0243902, 0.027027, 0.0322581 s and the step 0.001 s need a time base"):
        load_scenario(_write(tmp_path, text))
    controlled = load_scenario(_write(tmp_path, text + "step_control: {rtol: 1.0e-3, atol: 1.0e-6, max_step: 0.01}\n"))
    assert controlled.step_control is not None


@pytest.mark.slow
def test_200000_off_grid_points_load_and_schedule_in_seconds(tmp_path):
    times = [round((k + 0.37) * 4.9e-5, 9) for k in range(200_000)]       # 9.79996913 s at the end: 8 decimals
    body = "\n".join(f"      - [{t!r}, {math.sin(t)!r}]" for t in times)
    path = _write(tmp_path, "duration: 10.0\nstep: 2.0e-4\nreferences:\n"
                            "  y: {kind: cosine, amplitude: 1, angular_frequency: 1}\n"
                            "  x:\n    kind: points\n    points:\n" + body + "\n")
    started = time.process_time()           # this process's CPU time: other processes on the machine do not count
    scenario = load_scenario(path)
    split = events.schedule(scenario.duration, scenario.step, events.breakpoints(build_system(scenario), 10.0))
    elapsed = time.process_time() - started
    assert elapsed < 30.0, f"{elapsed:.1f} s"         # 4-6 s measured; a quadratic step in either takes minutes
    points = list(split.points())
    assert split.tick == 1e-8 and points[-1] == 10 ** 9 and len(points) == 200_000 + 50_000
    at = split.times()
    assert points[:4] == [1813, 6713, 11613, 16513] and points[4:6] == [20000, 21413]
    assert (at[1], at[4], at[5]) == (1.813e-05, 0.00016513, 20000 * 1e-8)
    assert at[points.index(979996913) + 1] == 9.79996913 and at[-1] == 10 ** 9 * 1e-8
