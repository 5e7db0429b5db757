import math

import numpy as np
import pytest

from cosim.models import fuzzy


def test_memberships_at_zero_by_hand():
    # N3 = 1/(1+e^10), N2 = e^-2.25, N1 = e^-0.25, P1 = e^-0.25, P2 = e^-2.25, P3 = 1/(1+e^10)
    expected = [1 / (1 + math.exp(10)), math.exp(-2.25), math.exp(-0.25),
                math.exp(-0.25), math.exp(-2.25), 1 / (1 + math.exp(10))]
    assert fuzzy.memberships(0.0) == pytest.approx(expected, rel=1e-12)


def test_memberships_at_two_by_hand():
    expected = [1 / (1 + math.exp(20)), math.exp(-12.25), math.exp(-6.25),
                math.exp(-2.25), math.exp(-0.25), 0.5]
    assert fuzzy.memberships(2.0) == pytest.approx(expected, rel=1e-12)


def test_sigmoids_do_not_overflow_far_outside_the_universe():
    m = fuzzy.memberships(1e6)
    assert np.all(np.isfinite(m)) and m[-1] == 1.0 and m[0] == 0.0
    assert sum(fuzzy.basis(-1e6, 1e6)) == pytest.approx(1.0)


def test_basis_sums_to_one_and_orders_rules_first_input_major():
    rng = np.random.default_rng(1)
    for z1, z2 in rng.uniform(-4, 4, size=(50, 2)):
        xi = np.array(fuzzy.basis(z1, z2))
        assert xi.shape == (36,)
        assert xi.sum() == pytest.approx(1.0, abs=1e-14)
        assert np.all(xi > 0)
    m1, m2 = fuzzy.memberships(0.3), fuzzy.memberships(-1.2)
    xi = fuzzy.basis(0.3, -1.2)
    # rule l = 6 (l1 - 1) + l2: l1 = P1 (4th set), l2 = N2 (2nd set) -> l = 20, index 19
    assert xi[19] == pytest.approx(m1[3] * m2[1] / (sum(m1) * sum(m2)), rel=1e-13)
