"""master/history.py: output samples and the approximations of a consumer's input."""
import numpy as np
import pytest

from cosim.master.history import DEPTH, OutputHistory, approximate, mean_weights


def test_approximation_weights_reproduce_polynomials_over_the_step():
    history = OutputHistory(1)
    for tick in (0, 1, 2):
        history.push(tick, np.array([3.0 + 2.0 * tick - 0.5 * tick ** 2]))
    # The mean of the quadratic over [2, 3] is exact; the line through the newest two is 5.0 + 0.5 * 0.5 * ...
    exact_mean = (3.0 * 1 + (9 - 4) - 0.5 * (27 - 8) / 3)
    assert approximate(history, np.array([0]), 2, None, 2, 1)[0] == pytest.approx(exact_mean, rel=1e-14)
    assert approximate(history, np.array([0]), 1, None, 2, 1)[0] == pytest.approx(5.0 + (5.0 - 4.5) * 0.5)
    assert approximate(history, np.array([0]), 0, None, 2, 1)[0] == 5.0
    assert approximate(history, np.array([0]), 1, 1, 1, 1)[0] == pytest.approx(4.5 + 1.5 * 0.5)  # Jacobi: up to tick 1
    assert mean_weights(np.array([0, 1]), 1, 1).sum() == pytest.approx(1.0)


def test_the_history_keeps_the_newest_samples_and_rolls_back():
    history = OutputHistory(2)
    for tick in range(DEPTH + 2):
        history.push(tick, np.array([tick, -tick]))
    assert history.count == DEPTH and list(history.ticks) == list(range(2, DEPTH + 2))
    assert history.usable(3) == 2 and list(history.newest(3)) == [3.0, -3.0]
    saved = history.snapshot()
    history.push(99, np.array([0.0, 0.0]))
    history.restore(saved)
    assert list(history.newest()) == [DEPTH + 1, -(DEPTH + 1)]


def test_with_fewer_samples_than_the_order_needs_the_order_drops():
    history = OutputHistory(1)
    history.push(0, np.array([2.0]))
    assert approximate(history, np.array([0]), 2, None, 0, 1)[0] == 2.0
