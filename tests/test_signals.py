"""Signal kinds: values, derivatives, breakpoints, reproducible noise; and the master landing on breakpoints."""
from __future__ import annotations

import re
import textwrap

import numpy as np
import pytest
from conftest import SCENARIOS

from cosim.errors import ScenarioError
from cosim.master.algorithms.events import schedule
from cosim.models.signals import (
    Chirp,
    Constant,
    Noise,
    Product,
    Ramp,
    Sinusoid,
    Square,
    Step,
    Sum,
    Table,
    TextSteps,
    Triangle,
)
from cosim.runs.cosimulation import simulate
from cosim.runs.monolithic_run import simulate_monolithic
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides

SMOOTH_SIGNALS = [
    Ramp(2.0, 0.3, -1.0), Sinusoid(0.7, 3.0, 0.2, 0.1), Square(1.5, 0.4, 0.3, 0.2, 0.05),
    Triangle(2.0, 0.5, 0.1, 0.02), Chirp(1.0, 0.5, 4.0, 1.5, 0.3), Table((0.0, 0.4, 1.0), (1.0, -2.0, 3.0)),
    Sum((Sinusoid(1.0, 2.0), Ramp(0.5))), Product((Sinusoid(1.0, 2.0), Triangle(1.0, 0.7, 0.5))),
]


@pytest.mark.parametrize("signal", SMOOTH_SIGNALS, ids=lambda s: type(s).__name__)
def test_the_derivative_is_the_slope_of_the_value_away_from_breakpoints(signal):
    h = 1e-6
    kinks = signal.breakpoints(0.0, 2.0)
    for t in np.linspace(0.013, 1.987, 157):
        if any(abs(t - k) < 3 * h for k in kinks):
            continue
        numeric = (signal.value(t + h) - signal.value(t - h)) / (2 * h)
        assert signal.derivative(t) == pytest.approx(numeric, rel=1e-6, abs=1e-6), t


def test_breakpoints_are_where_signals_jump_or_bend():
    assert Square(1.0, 0.4, 0.25, delay=0.1).breakpoints(0.0, 1.0) == pytest.approx((0.1, 0.2, 0.5, 0.6, 0.9))
    assert Triangle(1.0, 0.4).breakpoints(0.0, 1.0) == pytest.approx((0.2, 0.4, 0.6, 0.8))
    assert Table((0.0, 0.5, 2.0), (0.0, 1.0, 1.0)).breakpoints(0.0, 1.0) == (0.5,)
    assert Sum((Step(0.3, 0, 1), Ramp(1.0, 0.7))).breakpoints(0.0, 1.0) == (0.3, 0.7)
    assert Step(0.3, 0, 1).breakpoints(0.3, 1.0) == ()          # open interval: the start is not a breakpoint
    assert Square(1.0, 0.5).value(0.1) == 1.0 and Square(1.0, 0.5).value(0.3) == -1.0
    assert Triangle(2.0, 1.0).value(0.0) == -2.0 and Triangle(2.0, 1.0).value(0.5) == 2.0
    assert Table((0.0, 1.0), (1.0, 3.0), "previous").value(0.99) == 1.0
    assert Table((0.0, 1.0), (1.0, 3.0)).value(0.25) == 1.5 and Table((0.0, 1.0), (1.0, 3.0)).value(5.0) == 3.0


def test_noise_is_reproducible_whatever_order_it_is_asked_in_and_has_its_statistics():
    a, b = Noise(0.2, 1e-3, seed=7, mean=1.0), Noise(0.2, 1e-3, seed=7, mean=1.0)
    times = np.linspace(0.0, 10.0, 10_001)[:-1] + 1e-4
    forward = [a.value(t) for t in times]
    backward = [b.value(t) for t in times[::-1]][::-1]
    assert forward == backward
    assert Noise(0.2, 1e-3, seed=8, mean=1.0).value(0.5) != a.value(0.5)
    assert a.value(0.0101) == a.value(0.0109)                     # held over its sample time
    assert np.mean(forward) == pytest.approx(1.0, abs=0.01) and np.std(forward) == pytest.approx(0.2, rel=0.03)


def test_two_rows_at_one_time_are_an_event_under_either_interpolation():
    """The earlier row holds (or is reached) up to the time, the later from it on."""
    linear = Table((0.0, 1.0, 1.0, 2.0), (0.0, 2.0, 10.0, 12.0))
    assert [linear.value(t) for t in (0.5, 0.999, 1.0, 1.5, 3.0)] == pytest.approx([1.0, 1.998, 10.0, 11.0, 12.0])
    assert linear.derivative(0.5) == 2.0 and linear.derivative(1.5) == 2.0
    held = Table((0.0, 1.0, 1.0, 2.0), (0.0, 2.0, 10.0, 12.0), "previous")
    assert [held.value(t) for t in (0.5, 0.999, 1.0, 1.5, 2.0)] == [0.0, 0.0, 10.0, 10.0, 12.0]
    first = Table((0.0, 0.0, 1.0), (5.0, 7.0, 7.0))               # an event at the first time
    assert first.value(-1.0) == 5.0 and first.value(0.0) == 7.0
    assert linear.breakpoints(0.0, 3.0) == (1.0, 1.0, 2.0)


def test_a_table_lands_on_its_rows_or_only_on_its_jumps():
    rows = (0.0, 0.5, 1.0, 1.0, 1.5, 2.0)
    assert Table(rows, (0, 1, 1, 3, 3, 4)).breakpoints(0, 3) == (0.5, 1.0, 1.0, 1.5, 2.0)
    jumps = Table(rows, (0, 1, 1, 3, 3, 4), lands_on="jumps")
    assert jumps.breakpoints(0, 3) == (1.0,) and jumps.breakpoint_count(0, 3) == 1
    held = Table(rows, (0, 1, 1, 3, 3, 4), "previous", "jumps")      # a held value jumps where it changes
    assert held.breakpoints(0, 3) == (0.5, 1.0, 2.0) and held.breakpoint_count(0.5, 2.0) == 1
    with pytest.raises(ValueError, match="breakpoints must be 'rows' or 'jumps'"):
        Table(rows, (0, 1, 1, 3, 3, 4), lands_on="every")


@pytest.mark.parametrize("times, message", [
    ((0.0, 0.5, 0.4), "times must not go back: sample 3 (t = 0.4) comes after sample 2 (t = 0.5)"),
    ((0.0, 0.5, 0.5, 0.5), "samples 2, 3 and 4 share t = 0.5: at most two samples may share a time"),
])
def test_a_table_refuses_times_that_go_back_or_three_rows_at_one_time(times, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        Table(times, tuple(range(len(times))))
    with pytest.raises(ValueError, match=re.escape(message)):
        TextSteps(times, tuple("abcd"[:len(times)]))


def test_texts_are_held_from_their_times_and_land_where_they_change():
    texts = TextSteps((0.0, 1.0, 2.0, 2.0, 3.0), ("a", "a", "b", "c", "c"))
    assert texts.breakpoints(0.0, 5.0) == (2.0,)
    codes = {"a": 0.0, "c": 7.0, "b": 3.0}
    coded = texts.coded(codes.__getitem__)
    assert coded.interpolation == "previous"
    assert [coded.value(t) for t in (-1.0, 0.5, 1.999, 2.0, 9.0)] == [0.0, 0.0, 0.0, 7.0, 7.0]


def _scenario(tmp_path, references: str, extra: str = ""):
    path = tmp_path / "s.yaml"
    path.write_text(textwrap.dedent("""
        duration: 1.0
        step: 1.0e-3
        references:
    """) + textwrap.indent(textwrap.dedent(references), "  ") + textwrap.dedent(extra))
    return load_scenario(path)


def test_every_signal_kind_is_read_from_a_scenario(tmp_path):
    (tmp_path / "traj.csv").write_text("time,x,y\n0,0,1\n0.5,1,1\n1,0,2\n")
    scenario = _scenario(tmp_path, """
        x: {kind: sum, terms: [{kind: ramp, slope: 2, start_time: 0.1},
                               {kind: product, factors: [{kind: square, amplitude: 1, period: 0.2},
                                                         {kind: triangle, amplitude: 1, period: 0.4}]},
                               {kind: chirp, amplitude: 1, f0: 0.5, f1: 2, sweep_time: 1},
                               {kind: noise, std: 0.01, sample_time: 1.0e-3, seed: 3},
                               {kind: points, points: [[0, 0], [1, 1]]}]}
        y: {kind: table, file: traj.csv, column: y, interpolation: previous}
    """)
    x, y = scenario.xy.references["x"], scenario.xy.references["y"]
    assert isinstance(x, Sum) and [type(t).__name__ for t in x.terms] == ["Ramp", "Product", "Chirp", "Noise", "Table"]
    assert y.value(0.7) == 1.0 and y.value(1.0) == 2.0


def test_a_jump_between_communication_points_is_landed_on_exactly(fmu_dir):
    """A disturbance step at 0.10003 s, communication step 2e-4 s: the master steps to 0.10003 s and on."""
    base = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.2)
    scenario = base.with_xy(disturbances={"x": Step(0.10003, 10.0, 0.0), "y": Constant(10.0)})
    plan = schedule(0.2, 2e-4, (0.10003,))
    assert plan.tick == pytest.approx(1e-5) and len(list(plan.points())) == 1001
    run = simulate(scenario, fmu_dir).results
    t = run["time"].to_numpy()
    k = int(np.flatnonzero(t == 0.10003)[0])
    assert t[k - 1] == pytest.approx(0.1) and t[k + 1] == pytest.approx(0.1002)
    assert run["disturbance.x"].iloc[k - 1] == 10.0 and run["disturbance.x"].iloc[k] == 0.0
    regular = np.delete(t, k)
    assert np.allclose(regular, np.arange(1001) * 2e-4, rtol=0, atol=1e-15)
    mono = simulate_monolithic(scenario).results
    assert np.array_equal(mono["time"].to_numpy(), t)
    assert np.max(np.abs(mono["stage.x.position"] - run["stage.x.position"])) < 1e-3


def test_a_jump_on_the_grid_keeps_the_grid_and_acts_at_its_own_time(fmu_dir, tmp_path):
    plan = schedule(1.0, 0.01, (0.5, 0.25))
    assert not plan.splits and plan.exact == {50: 0.5, 25: 0.25}
    # 5 * 3e-4 is 0.0014999999999999998: without its own time the jump at 0.0015 would act a step late
    base = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.003, step=3e-4)
    scenario = base.with_xy(disturbances={"x": Step(0.0015, 0.0, 10.0), "y": Constant(10.0)})
    run = simulate(scenario, fmu_dir).results
    assert len(run) == 11 and run["time"].iloc[5] == 0.0015
    assert run["disturbance.x"].iloc[4] == 0.0 and run["disturbance.x"].iloc[5] == 10.0
    assert np.array_equal(simulate_monolithic(scenario).results["time"], run["time"])


def test_a_missing_table_is_named(tmp_path):
    with pytest.raises(ScenarioError, match="references.x.file: CSV file .*missing.csv not found"):
        _scenario(tmp_path, "x: {kind: table, file: missing.csv, column: x}\ny: {kind: constant, value: 0}")


@pytest.mark.slow
def test_a_friction_parameter_can_follow_a_signal_in_the_fmu_and_the_monolithic_model(fmu_dir, tmp_path):
    text = textwrap.dedent("""
        duration: 1.0
        step: 2.0e-4
        stage:
          x:
            Kv: {kind: step, time: 0.50003, before: 0.02, after: 2.0}
        contour: {kind: circle, radius: 1, angular_speed: 1}
        disturbances:
          x: {kind: constant, value: 10}
          y: {kind: constant, value: 10}
    """)
    path = tmp_path / "friction.yaml"
    path.write_text(text)
    scenario = load_scenario(path)
    assert scenario.xy.stage_parameters["x.Kv"] == 0.02 and isinstance(scenario.xy.stage_signals["x.Kv"], Step)
    run = simulate(scenario, fmu_dir).results
    k = int(np.flatnonzero(run["time"].to_numpy() == 0.50003)[0])
    assert run["stage.x.Kv"].iloc[k - 1] == 0.02 and run["stage.x.Kv"].iloc[k] == 2.0
    mono = simulate_monolithic(scenario).results
    constant = simulate_monolithic(scenario.with_xy(stage_signals={}), times=mono["time"].to_numpy()).results
    columns = ["stage.x.position", "stage.y.position"]
    assert np.max(np.abs(run[columns].to_numpy() - mono[columns].to_numpy())) < 5e-4      # measured 4.3e-4
    assert np.max(np.abs(mono[columns].to_numpy() - constant[columns].to_numpy())) > 5e-3  # the change acts
    path.write_text(text.replace("Kv: {kind: step", "sgn_epsilon: {kind: step"))
    with pytest.raises(ScenarioError, match="stage.x.sgn_epsilon: only Kt, J, B, Fc, Fs, vs, Kv can follow a signal"):
        load_scenario(path)


@pytest.mark.parametrize("signal", [
    Square(1.0, 0.0137, 0.3, delay=0.004), Triangle(1.0, 0.021, delay=-0.005), Noise(1.0, 0.0013, 3),
    Table(tuple(0.01 * k for k in range(-5, 300)), tuple(range(305))), Step(0.5, 0, 1), Ramp(1.0, 1.5),
    Sum((Step(0.3, 0, 1), Square(1.0, 0.05))), Product((Constant(2.0), Triangle(1.0, 0.1)))],
    ids=lambda s: type(s).__name__)
def test_a_breakpoint_count_is_the_number_of_breakpoints_without_listing_them(signal):
    for start, end in ((0.0, 1.0), (0.25, 2.0), (1.0, 1.0)):
        listed = len(signal.breakpoints(start, end))
        assert abs(signal.breakpoint_count(start, end) - listed) <= 2, (start, end)   # at most one at either end
    assert Table((0.0, 0.5, 2.0), (0.0, 1.0, 1.0)).breakpoint_count(0.0, 1.0) == 1
    assert Square(1.0, 1e-6).breakpoint_count(0.0, 10.0) == pytest.approx(2e7, abs=2)      # counted, not listed
