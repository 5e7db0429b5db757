"""master/timebase.py: time as integer ticks."""
import pytest

from cosim.errors import CosimError
from cosim.master.timebase import TimeBase, whole_ratio


def test_time_after_a_million_steps_is_exact_and_a_running_sum_is_not():
    base = TimeBase(1e-4, start=0.25)
    running = 0.25
    for _ in range(1_000_000):
        running += 1e-4
    assert base.time(1_000_000) == 0.25 + 1_000_000 * 1e-4 == 100.25
    assert running != 100.25                       # the drift integer ticks avoid
    assert base.ticks(100.0, "duration") == 1_000_000


def test_an_exact_time_replaces_the_product_at_its_tick():
    base = TimeBase(3e-4, exact={5: 0.0015})
    assert 5 * 3e-4 != 0.0015 and base.time(5) == 0.0015 and base.time(4) == 4 * 3e-4


@pytest.mark.parametrize("value, unit, expected", [(4e-4, 1e-4, 4), (1e-4, 1e-4, 1), (2.5e-4, 1e-4, None),
                                                   (0.5e-4, 1e-4, None), (0.3, 0.1, 3)])
def test_whole_ratio(value, unit, expected):
    assert whole_ratio(value, unit) == expected


def test_a_duration_that_is_not_whole_ticks_is_refused_naming_it():
    with pytest.raises(CosimError, match=r"instance 'v': step 0.00025 s is not a whole number .*ratio 2\.5"):
        TimeBase(1e-4).ticks(2.5e-4, "instance 'v': step")
    with pytest.raises(CosimError, match="finite number > 0"):
        TimeBase(0.0)
