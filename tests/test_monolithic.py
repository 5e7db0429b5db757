"""The monolithic reference: against independent fixed-step integration, its friction events, its parameters."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import SCENARIOS
from fmpy import read_model_description

from cosim.master.algorithms.events import regular_grid
from cosim.master.system_spec import SystemSpec
from cosim.models.signals import Step
from cosim.runs.cosimulation import simulate
from cosim.runs.monolithic_run import simulate_monolithic
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides, with_stage_parameters
from cosim.xy import monolithic
from cosim.xy.monolithic import STUCK, ClosedLoopModel, MonolithicError, SolverSettings, solve
from cosim.xy.xy_system import build_system

POSITIONS = (0, 38)       # x and y position in the state vector: [x, x', theta[1..36]] per axis


def _circle(duration: float, **stage):
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=duration)
    return with_stage_parameters(scenario, stage) if stage else scenario


def _fixed_step_rk4(model: ClosedLoopModel, duration: float, h: float) -> np.ndarray:
    """Classical RK4 at a fixed step, with sgn(v) evaluated from v: no events, no solve_ivp."""
    y = tuple(model.initial_state)
    modes = (None,) * len(model.loops)
    n = round(duration / h)
    y = np.array(y)

    def f(t: float, state: np.ndarray) -> np.ndarray:
        return np.asarray(model.derivative(t, state, modes))

    for k in range(n):
        t = k * h
        k1 = f(t, y)
        k2 = f(t + h / 2, y + h / 2 * k1)
        k3 = f(t + h / 2, y + h / 2 * k2)
        k4 = f(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


@pytest.mark.slow
def test_smooth_friction_agrees_with_fixed_step_rk4():
    """RK4 at 1e-5 s is within 1e-9 here (its error falls 15x from 2e-5 s); DOP853 at rtol 1e-10 within 1e-13."""
    model = ClosedLoopModel.from_system(build_system(_circle(0.15, **{"x.sgn_epsilon": 1e-2, "y.sgn_epsilon": 1e-2})))
    reference = solve(model, np.array([0.0, 0.15])).states[-1]
    rk4 = _fixed_step_rk4(model, 0.15, 1e-5)
    assert reference[list(POSITIONS)] == pytest.approx(rk4[list(POSITIONS)], abs=2e-9)
    assert reference == pytest.approx(rk4, rel=1e-7, abs=1e-7)


def test_sharp_friction_events_agree_with_fixed_step_rk4_through_a_stick():
    """Fixed-step RK4 with the sharp sgn chatters while the axis sticks, and so stays near v = 0.

    Treating the stick as a reversal instead gives endless events at 0.0486 s; the
    event solution and RK4 at 1e-5 s agree within 1.2e-8 (measured) across it.
    """
    model = ClosedLoopModel.from_system(build_system(_circle(0.06)))
    solution = solve(model, np.array([0.0, 0.06]))
    assert [(axis, what) for _, axis, what in solution.events] == [
        ("y", "velocity zero -> stuck"), ("y", "released forward -> forward")]   # at 0.0486 s and 0.0491 s
    rk4 = _fixed_step_rk4(model, 0.06, 1e-5)
    assert solution.states[-1][list(POSITIONS)] == pytest.approx(rk4[list(POSITIONS)], abs=3e-8)


def test_a_stuck_axis_holds_still_while_static_friction_can_hold_it():
    scenario = _circle(0.06)
    model = ClosedLoopModel.from_system(build_system(scenario))
    times = np.linspace(0.0, 0.06, 601)
    solution = solve(model, times)
    (t_stick, _, _), (t_release, _, _) = solution.events
    y_loop, part = model.loops[1], model.slices()[1]
    inside = (times > t_stick) & (times < t_release)
    assert inside.sum() >= 3
    for t, y in zip(times[inside], solution.states[inside]):
        assert y[part.start + 1] == 0.0
        a_forward, a_backward = y_loop.accelerations_at_rest(t, y[part])
        assert a_forward <= 0.0 <= a_backward       # the drive torque is within +-Fs
    assert monolithic._mode_at_rest(-1.0, 1.0) == STUCK


@pytest.mark.slow
def test_a_step_in_a_source_ends_a_segment_and_acts_from_its_time(fmu_dir):
    """With the jump as a segment end the solver rejects no step at it: fewer evaluations, the same result."""
    scenario = _circle(0.6)
    scenario = scenario.with_xy(disturbances={"x": Step(0.3, 10.0, -5.0), "y": scenario.xy.disturbances["y"]})
    model = ClosedLoopModel.from_system(build_system(scenario))
    assert model.breakpoints_in(0.0, 0.6) == (0.3,)
    times = regular_grid(0.6, 1e-3)
    split = solve(model, times)
    model.breakpoints_in = lambda start, end: ()
    across = solve(model, times)
    assert split.rhs_evaluations < across.rhs_evaluations    # measured: 16787 against 17505
    assert np.max(np.abs(split.states[:, list(POSITIONS)] - across.states[:, list(POSITIONS)])) < 1e-8
    mono = simulate_monolithic(scenario).results
    cosim = simulate(with_overrides(scenario, step=1e-4), fmu_dir).results
    k = 2   # monolithic at 2e-4, co-simulation at 1e-4
    assert np.max(np.abs(cosim["stage.x.position"].to_numpy()[::k] - mono["stage.x.position"].to_numpy())) < 5e-4


def test_the_solver_stops_on_request_and_keeps_what_it_computed():
    model = ClosedLoopModel.from_system(build_system(_circle(1.0)))
    calls = []
    solution = solve(model, regular_grid(1.0, 1e-3), should_stop=lambda: calls.append(1) or len(calls) > 10_000)
    assert not solution.complete and "interrupted" in solution.reason
    assert 1 < len(solution.times) < 1001
    assert np.all(np.diff(solution.times) > 0)


def test_every_fmu_parameter_is_known_to_the_monolithic_model_with_the_same_default(stage_fmu, controller_fmu):
    """Catches the two drifting apart: a new FMU parameter, or a default changed on one side only."""
    scenario = _circle(1.0)
    spec = build_system(scenario)
    defaults = {}
    for fmu, instance in ((stage_fmu, "stage"), (controller_fmu, "controller_x")):
        md = read_model_description(str(fmu))
        params = {v.name: float(v.start) for v in md.modelVariables
                  if v.causality == "parameter" or (v.causality == "local" and v.initial == "exact")}
        defaults[instance] = params
    # The model built from the FMUs' own start values equals the one built from no values (its defaults).
    from_fmus = SystemSpec(tuple(dataclasses.replace(i, parameters=defaults["stage" if i.name == "stage" else "controller_x"])
                                 for i in spec.instances), spec.connections, spec.sources)
    empty = SystemSpec(tuple(dataclasses.replace(i, parameters={}) for i in spec.instances), spec.connections, spec.sources)
    a, b = ClosedLoopModel.from_system(from_fmus), ClosedLoopModel.from_system(empty)
    for la, lb in zip(a.loops, b.loops):
        assert la.plant == lb.plant
        assert la.controller == lb.controller
        assert np.array_equal(la.initial_state, lb.initial_state)


OVERRIDE_BASE = dict(duration=0.3, step=1e-4)
POSITION_COLUMNS = ["stage.x.position", "stage.y.position"]


@pytest.fixture(scope="module")
def override_base(fmu_dir):
    base = with_overrides(_circle(OVERRIDE_BASE["duration"]), step=OVERRIDE_BASE["step"])
    return base, simulate(base, fmu_dir).results[POSITION_COLUMNS].to_numpy(), \
        simulate_monolithic(base).results[POSITION_COLUMNS].to_numpy()


@pytest.mark.parametrize("instance, name, value", [
    ("stage", "x.Fc", 5.0), ("stage", "y.J", 1e-2), ("stage", "x.Kv", 2.0), ("stage", "x.position_start", 0.5),
    ("controller_y", "k2", 3.0), ("controller_x", "r", 10.0), ("controller_x", "theta_start[15]", 20.0)])
def test_a_parameter_override_reaches_the_fmu_and_the_monolithic_model(fmu_dir, override_base, instance, name, value):
    """The change an override makes is the same in both; the coupling error cancels in the difference.

    An override that reached only one of them would differ by 100 % of the change.
    """
    base, cosim_before, mono_before = override_base
    if instance == "stage":
        changed = with_stage_parameters(base, {name: value})
    else:
        axis = instance[-1]
        params = {**base.xy.controller_parameters, axis: {**base.xy.controller_parameters[axis], name: value}}
        changed = base.with_xy(controller_parameters=params)
    cosim_effect = simulate(changed, fmu_dir).results[POSITION_COLUMNS].to_numpy() - cosim_before
    mono_effect = simulate_monolithic(changed).results[POSITION_COLUMNS].to_numpy() - mono_before
    size = np.max(np.abs(mono_effect))
    assert size > 1e-3
    assert np.max(np.abs(cosim_effect - mono_effect)) < 0.02 * size     # measured: at most 0.31 %


def test_the_monolithic_model_refuses_what_it_cannot_represent():
    spec = build_system(_circle(1.0))
    stage, *controllers = spec.instances
    unknown = SystemSpec((dataclasses.replace(stage, parameters={"x.friction_model": 2.0}), *controllers),
                         spec.connections, spec.sources)
    with pytest.raises(MonolithicError, match="x.friction_model.*no counterpart"):
        ClosedLoopModel.from_system(unknown)
    with pytest.raises(MonolithicError, match="built-in X-Y connections"):
        ClosedLoopModel.from_system(SystemSpec(spec.instances, spec.connections[1:], spec.sources))
    with pytest.raises(MonolithicError, match="no source"):
        ClosedLoopModel.from_system(SystemSpec(spec.instances, spec.connections, spec.sources[1:]))
    with pytest.raises(MonolithicError, match="solver method"):
        SolverSettings(method="Euler")
    model = ClosedLoopModel.from_system(spec)
    with pytest.raises(MonolithicError, match="stage.x.acceleration"):
        model.signal("stage.x.acceleration")
