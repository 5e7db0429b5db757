"""master/manipulators.py on mock instances: what each instance was fed, step by step.

The mock records the inputs it held at every ``do_step``: the values are
asserted against the signals evaluated at each step's start.
"""
from pathlib import Path

import pytest

from cosim.master.algorithms.fixed_step import GaussSeidel, Jacobi
from cosim.master.system_spec import Connection, InstanceSpec, Source, SystemSpec, VariableRef
from cosim.models.signals import Sinusoid, Step

from .mock_instance import mock_execution

FMU = Path("Integrator.fmu")
SINE = Sinusoid(1.0, 3.0)


def sourced(step: float | None = None) -> SystemSpec:
    return SystemSpec((InstanceSpec("a", FMU, {}, step),), (), (Source("drive", VariableRef("a", "u"), SINE),))


@pytest.mark.parametrize("algorithm", [Jacobi, GaussSeidel])
@pytest.mark.parametrize("instance_step", [None, 3e-2])
def test_a_source_is_evaluated_at_each_step_start_of_its_instance_and_held(algorithm, instance_step):
    with mock_execution(sourced(instance_step), 1e-2, algorithm(), stop_time=0.6) as ex:
        ex.run_until(0.6)
        steps = ex._factory.opened["a"].steps
    assert len(steps) == (20 if instance_step else 60)
    assert all(s.inputs["u"] == SINE.value(s.time) for s in steps)


def test_measurement_noise_is_added_to_what_the_connection_feeds():
    noise = Step(0.05, 0.0, 0.25)
    system = SystemSpec((InstanceSpec("a", FMU, {"x_start": 1.0}), InstanceSpec("b", FMU)),
                        (Connection(VariableRef("a", "x"), VariableRef("b", "u"), perturbation=noise),), ())
    with mock_execution(system, 1e-2, Jacobi(), stop_time=0.1) as ex:
        ex.run_until(0.1)
        fed = [(s.time, s.inputs["u"]) for s in ex._factory.opened["b"].steps]
    assert fed == [(pytest.approx(t), 1.0 + noise.value(t)) for t, _ in fed]
    assert fed[4][1] == 1.0 and fed[5][1] == 1.25            # a.x stays 1: a has no input


def test_a_pin_replaces_the_source_until_released_and_rolls_back_with_the_execution():
    with mock_execution(sourced(), 1e-2, Jacobi(), stop_time=1.0) as ex:
        steps = ex._factory.opened["a"].steps
        ex.run_until(0.1)
        ex.set("a.u", 7.0)
        ex.run_until(0.2)
        saved = ex.save()
        ex.release("a.u")
        ex.run_until(0.3)
        released = [(s.time, s.inputs["u"]) for s in steps[20:30]]
        ex.restore(saved)                        # the pin is back
        ex.run_until(0.4)
    fed = [s.inputs["u"] for s in steps]
    assert fed[:10] == [SINE.value(s.time) for s in steps[:10]]
    assert fed[10:20] == [7.0] * 10
    assert [u for _, u in released] == [SINE.value(t) for t, _ in released]      # released: the source again
    assert fed[30:] == [7.0] * 20                                                   # restored: pinned again


def test_a_manipulator_of_ones_own_acts_at_every_step_boundary_before_the_algorithm():
    class Doubler:
        """Feeds twice what the source gives; its state is the number of boundaries seen."""

        def __init__(self):
            self.boundaries = []

        def bind(self, host):
            self.position = host.input_position(VariableRef("a", "u"))

        def initialize(self, host):
            self.step(host, 0)

        def step(self, host, tick):
            self.boundaries.append(tick)
            inputs = host.inputs("a")
            inputs.assigned[self.position] = 2.0 * inputs.assigned[self.position]

        def save(self):
            return list(self.boundaries)

        def restore(self, state):
            self.boundaries = list(state)

    doubler = Doubler()
    with mock_execution(sourced(), 1e-2, GaussSeidel(), stop_time=0.05, manipulators=[doubler]) as ex:
        ex.run_until(0.05)
        steps = ex._factory.opened["a"].steps
    assert doubler.boundaries == [0, 0, 1, 2, 3, 4]
    assert all(s.inputs["u"] == 2.0 * SINE.value(s.time) for s in steps)


@pytest.mark.parametrize("algorithm", [Jacobi, GaussSeidel])
def test_a_jump_between_communication_points_is_fed_from_its_own_time_on(algorithm):
    """A step at 0.10003 s with a 2e-4 s step: the step that holds it is split there, and each do_step is fed
    the source's value at its own start (the old value up to 0.10003 s, the new one from then on)."""
    from cosim.master.algorithms.events import breakpoints, schedule

    jump = Step(0.10003, 1.0, -2.0)
    system = SystemSpec((InstanceSpec("a", FMU),), (), (Source("load", VariableRef("a", "u"), jump),))
    split = schedule(0.2, 2e-4, breakpoints(system, 0.2))
    with mock_execution(system, split.tick, algorithm(), stop_time=0.2, exact_times=split.exact) as ex:
        ex.run_points(split.points())
        steps = ex._factory.opened["a"].steps
    starts = [s.time for s in steps]
    assert 0.10003 in starts and len(steps) == 1001
    assert all(s.inputs["u"] == jump.value(s.time) for s in steps)
    k = starts.index(0.10003)
    assert steps[k - 1].inputs["u"] == 1.0 and steps[k].inputs["u"] == -2.0
    assert steps[k - 1].step == pytest.approx(3e-5) and steps[k].step == pytest.approx(1.7e-4)


def test_a_source_is_evaluated_once_per_communication_point_for_the_observers_and_its_slow_instance():
    """Multi-rate: the instance steps every 3 ticks (20 steps in 0.6 s) and gets the source's value at each of
    its step starts; the source is evaluated once at each of the 61 points (t0 included), whoever asks."""
    calls = []

    class Counting:
        def value(self, t):
            calls.append(t)
            return 2.0 * t

        def derivative(self, t):
            return 0.0

        def breakpoints(self, start, end):
            return ()

    system = SystemSpec((InstanceSpec("a", FMU, {}, 3e-2),), (), (Source("drive", VariableRef("a", "u"), Counting()),))
    with mock_execution(system, 1e-2, Jacobi(), stop_time=0.6) as ex:
        ex.run_until(0.6)
        steps = ex._factory.opened["a"].steps
        points = [ex.time_at(k) for k in range(61)]
    assert calls == points
    assert len(steps) == 20 and all(s.inputs["u"] == 2.0 * s.time for s in steps)
