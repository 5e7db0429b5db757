import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from cosim.models.adaptive_fuzzy import FUZZY_INPUTS_ERROR, AdaptiveFuzzyLaw, AdaptiveFuzzyParameters, solve_lyapunov


def test_P_for_the_paper_gains_by_hand():
    # A = [[0,1],[-10,-1]], Q = 50 I: -20 b = -50, a - b - 10 c = 0, 2b - 2c = -50
    law = AdaptiveFuzzyLaw(AdaptiveFuzzyParameters())
    assert law.P == pytest.approx(np.array([[277.5, 2.5], [2.5, 27.5]]), rel=1e-13)
    assert law.p_n == pytest.approx([2.5, 27.5], rel=1e-13)


@pytest.mark.parametrize("k1,k2,q", [(1, 10, (50, 0, 50)), (10, 1, (50, 0, 50)), (3.3, 0.7, (2, 0.5, 1))])
def test_P_solves_the_lyapunov_equation_and_is_positive_definite(k1, k2, q):
    params = AdaptiveFuzzyParameters(k1=k1, k2=k2, q11=q[0], q12=q[1], q22=q[2])
    P = AdaptiveFuzzyLaw(params).P
    A, Q = params.A, params.Q
    assert A.T @ P + P @ A == pytest.approx(-Q, abs=1e-10 * np.abs(Q).max())
    assert np.all(np.linalg.eigvalsh(P) > 0)
    # an independent solver: scipy solves A X + X A^H = Q
    assert P == pytest.approx(solve_continuous_lyapunov(A.T, -Q), rel=1e-10)


def test_the_closed_form_p_solves_the_lyapunov_equation_for_random_designs():
    """Against scipy's solver, over designs far from the paper's (any Hurwitz A, any positive definite Q)."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        k1, k2 = 10.0 ** rng.uniform(-2, 2, size=2)
        q11, q22 = 10.0 ** rng.uniform(-2, 2, size=2)
        q12 = rng.uniform(-0.99, 0.99) * np.sqrt(q11 * q22)
        params = AdaptiveFuzzyParameters(k1=k1, k2=k2, q11=q11, q12=q12, q22=q22)
        assert solve_lyapunov(params) == pytest.approx(solve_continuous_lyapunov(params.A.T, -params.Q), rel=1e-9)


@pytest.mark.parametrize("bad", [dict(k1=0), dict(k2=-1), dict(r=0), dict(q11=1, q12=2, q22=1),
                                 dict(q22=float("nan")), dict(fuzzy_inputs=7)])
def test_invalid_design_parameters_are_refused(bad):
    with pytest.raises(ValueError):
        AdaptiveFuzzyLaw(AdaptiveFuzzyParameters(**bad))


def test_adaptive_law_moves_theta_to_reduce_the_error():
    """Stage lags the reference (e > 0): u must grow, so that b u accelerates the stage towards it."""
    law = AdaptiveFuzzyLaw(AdaptiveFuzzyParameters())
    theta = np.zeros(36)
    reference, state = (0.6, 0.2), (0.1, 0.0)
    for _ in range(10):
        xi = law.basis(reference, state)
        before = law.control(theta, xi)
        theta = theta + 1e-3 * np.array(law.theta_rate(reference, state, xi))
        assert law.control(theta, xi) > before
    # and the other way round
    reference, state = state, reference
    xi = law.basis(reference, state)
    assert law.control(theta + 1e-3 * np.array(law.theta_rate(reference, state, xi)), xi) < law.control(theta, xi)
    # the rate is r (e^T p_n) xi exactly; here e = (0.1 - 0.6, 0.0 - 0.2)
    assert law.theta_rate(reference, state, xi) == pytest.approx(50 * (-0.5 * 2.5 - 0.2 * 27.5) * np.array(xi), rel=1e-13)
    # and a step advances theta by h times it
    assert law.advanced(theta, reference, state, xi, 1e-3) == pytest.approx(
        theta + 1e-3 * np.array(law.theta_rate(reference, state, xi)), rel=1e-13, abs=1e-15)


def test_error_inputs_use_the_tracking_error():
    law = AdaptiveFuzzyLaw(AdaptiveFuzzyParameters(fuzzy_inputs=FUZZY_INPUTS_ERROR))
    from cosim.models import fuzzy
    assert law.basis((1.0, 0.5), (0.25, 0.0)) == pytest.approx(fuzzy.basis(0.75, 0.5))


def test_the_control_sum_depends_on_no_order_of_the_rules():
    """u = theta^T xi is exactly rounded, so any order of the 36 products gives the same bits (a BLAS dot or a
    loop does not: their rounding depends on the order, and OpenBLAS's order on the CPU)."""
    law = AdaptiveFuzzyLaw(AdaptiveFuzzyParameters())
    rng = np.random.default_rng(5)
    orders_differ = False
    for _ in range(200):
        theta = rng.normal(scale=rng.uniform(0.1, 100.0), size=36).tolist()
        xi = law.basis((rng.uniform(-3, 3), rng.uniform(-3, 3)), (rng.uniform(-3, 3), rng.uniform(-3, 3)))
        u = law.control(theta, xi)
        assert u == math.fsum(t * x for t, x in zip(theta, xi))
        perm = rng.permutation(36)
        assert law.control([theta[i] for i in perm], [xi[i] for i in perm]) == u
        looped = 0.0
        for i in perm:
            looped += theta[i] * xi[i]
        orders_differ |= looped != u
    assert orders_differ          # the test's data can tell an ordered sum from an exact one
