"""master/algorithms/base.py: which instances are due at each tick of a multi-rate schedule."""
from types import SimpleNamespace

from cosim.master.algorithms.base import due_schedule


def test_the_due_schedule_repeats_after_the_least_common_multiple_of_the_rates():
    host = SimpleNamespace(rates={"fast": 1, "half": 2, "third": 3}, macro_ticks=6)
    schedule = due_schedule(host, ("third", "fast", "half"))
    assert schedule == (("third", "fast", "half"), ("fast",), ("fast", "half"), ("third", "fast"),
                        ("fast", "half"), ("fast",))
