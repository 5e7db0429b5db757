"""master/algorithms/events.py: landing on the sources' breakpoints."""
from pathlib import Path

import pytest

from cosim.errors import CosimError
from cosim.master.algorithms.events import breakpoints, communication_times, regular_grid, schedule
from cosim.master.system import InstanceSpec, Source, SystemSpec, VariableRef
from cosim.models.signals import Step


def test_an_off_grid_breakpoint_splits_its_step_and_gets_its_own_float():
    split = schedule(0.001, 2e-4, [3e-4])
    assert split.tick == pytest.approx(1e-4) and split.points == (2, 3, 4, 6, 8, 10)
    assert split.exact == {3: 3e-4} and split.times()[2] == 3e-4


def test_an_on_grid_breakpoint_keeps_the_grid_with_its_own_float_at_its_tick():
    split = schedule(0.003, 3e-4, [0.0015])
    assert split.points is None and split.exact == {5: 0.0015} and split.tick == 3e-4
    assert schedule(0.003, 3e-4, []) is None


def test_breakpoints_come_from_the_sources_inside_the_run():
    system = SystemSpec((InstanceSpec("a", Path("Integrator.fmu")),), (),
                        (Source("s", VariableRef("a", "u"), Step(0.5, 0.0, 1.0)),
                         Source("late", VariableRef("a", "u"), Step(2.0, 0.0, 1.0))))
    assert breakpoints(system, 1.0) == (0.5,)
    assert list(communication_times(system, 1.0, 0.25)) == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert list(communication_times(system, 1.2, 0.4)) == pytest.approx([0.0, 0.4, 0.5, 0.8, 1.2])
    assert list(regular_grid(0.4, 0.1)) == [0.0, 0.1, 0.2, 0.30000000000000004, 0.4]


def test_a_time_base_finer_than_the_duration_allows_is_refused():
    with pytest.raises(CosimError, match="need a time base finer than the duration allows"):
        schedule(1e10, 0.1, [3e-9])
