"""master/algorithms/events.py: landing on the sources' breakpoints."""
from pathlib import Path

import pytest

from cosim.errors import CosimError
from cosim.master.algorithms.events import breakpoints, communication_times, regular_grid, schedule
from cosim.master.system_spec import InstanceSpec, Source, SystemSpec, VariableRef
from cosim.models.signals import Step


def test_an_off_grid_breakpoint_splits_its_step_and_gets_its_own_float():
    split = schedule(0.001, 2e-4, [3e-4])
    assert split.tick == pytest.approx(1e-4) and tuple(split.points()) == (2, 3, 4, 6, 8, 10)
    assert split.exact == {3: 3e-4} and split.times()[2] == 3e-4


def test_an_on_grid_breakpoint_keeps_the_grid_with_its_own_float_at_its_tick():
    split = schedule(0.003, 3e-4, [0.0015])
    assert not split.splits and split.exact == {5: 0.0015} and split.tick == 3e-4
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


def _brute_force(duration, step, events):
    """The schedule by definition: the tick is the largest that holds the step and the off-grid events (each the
    decimal it is written as), and every tick is looked at."""
    from decimal import Decimal
    from fractions import Fraction
    from math import gcd, lcm

    exact = {e: Fraction(*Decimal(repr(e)).as_integer_ratio()) for e in events}
    h = Fraction(*Decimal(repr(step)).as_integer_ratio())
    off = [e for e in events if (exact[e] / h).denominator != 1]
    values = [h, *(exact[e] for e in off)]
    denominator = lcm(*(v.denominator for v in values))
    tick = Fraction(gcd(*(v.numerator * denominator // v.denominator for v in values)), denominator)
    ticks = {int(exact[e] / tick): e for e in events}
    per_step, end = int(h / tick), int(Fraction(*Decimal(repr(duration)).as_integer_ratio()) / tick)
    return tick == h, tick, tuple(k for k in range(1, end + 1) if k % per_step == 0 or k in ticks), ticks


@pytest.mark.parametrize("seed", range(40))
def test_the_schedule_is_the_brute_force_one(seed):
    import random

    rng = random.Random(seed)
    step = rng.choice([1e-4, 2e-4, 3e-4, 1e-3, 0.25, 0.1])
    duration = round(step * rng.randint(1, 60), 9)
    events = sorted({round(rng.uniform(0, duration), rng.randint(2, 6)) for _ in range(rng.randint(1, 8))}
                    | {round(step * rng.randint(1, 60), 9)})
    events = [e for e in events if 0 < e < duration]
    split = schedule(duration, step, events)
    if not events:
        assert split is None
        return
    on_grid, tick, points, ticks = _brute_force(duration, step, events)
    if on_grid:
        assert not split.splits and split.tick == step and split.exact == ticks
        return
    assert split.tick == float(tick) and tuple(split.points()) == points and split.exact == ticks
    # a breakpoint's time is its own float, a grid point's n * step, as in a run without breakpoints
    per_step = round(step / float(tick))
    assert list(split.times()) == [0.0, *(ticks.get(p, (p // per_step) * step) for p in points)]


def test_a_time_is_the_decimal_it_is_written_as():
    from cosim.master.algorithms.events import rational

    assert rational(9.79996913) == (979996913, 10 ** 8)       # the nearest fraction to its float is 14 digits long
    assert rational(2e-4) == (1, 5000) and rational(1 / 3) == (1, 3) and rational(0.1 + 0.2) == (3, 10)
    assert rational(5e-10) == (1, 10 ** 9)                     # below the resolution: the nearest with 10**9


def test_a_long_run_with_one_breakpoint_off_the_grid_is_scheduled_without_a_list_of_its_steps():
    """1000 s at 1e-4 s (10 million steps) with one breakpoint off the grid: the schedule holds the grid's rule
    and the one extra tick, and the points come one at a time (it took 49 s and 811 MB as a tuple)."""
    import itertools
    import time

    started = time.perf_counter()
    split = schedule(1000.0, 1e-4, [0.00015])
    assert time.perf_counter() - started < 1.0
    assert split.splits and split.tick == pytest.approx(5e-5) and split.per_step == 2 and list(split.extra) == [3]
    assert list(itertools.islice(split.points(), 4)) == [2, 3, 4, 6] and split.end == 20_000_000
