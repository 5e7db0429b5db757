import math

import pytest

from cosim.models import integrators, stage


def _friction(v: float, p: stage.AxisParameters) -> float:
    """T_f(v) as the model sees it: the acceleration with no drive and no load is -(B v + T_f(v)) / J."""
    return -stage.acceleration(v, 0.0, 0.0, p) * p.J - p.B * v


@pytest.mark.parametrize("v,expected", [
    # Fc sgn v + (Fs - Fc) exp(-(v/vs)^2) sgn v + Kv v with Table 1's values, by hand
    (1.0, 0.15 - 0.06 * math.exp(-0.01) + 0.02),
    (-2.0, -0.15 + 0.06 * math.exp(-0.04) - 0.04),
    (10.0, 0.15 - 0.06 * math.exp(-1.0) + 0.2),
    (0.0, 0.0),
])
def test_friction_follows_eq2(v, expected):
    assert _friction(v, stage.X_AXIS) == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_smooth_sign_is_tanh():
    p = stage.X_AXIS.with_values(sgn_epsilon=0.01)
    assert _friction(0.005, p) == pytest.approx(
        (0.15 - 0.06 * math.exp(-0.005 ** 2 / 100)) * math.tanh(0.5) + 0.02 * 0.005, rel=1e-12)
    assert _friction(1.0, p) == pytest.approx((0.15 - 0.06 * math.exp(-0.01)) * math.tanh(100.0) + 0.02, rel=1e-12)


def test_a_given_direction_replaces_the_sign():
    """The monolithic model's stuck-branch calls: at v = 0 the friction is +-Fs, whatever sgn(0) is."""
    p = stage.X_AXIS
    assert stage.acceleration(0.0, 1.0, 0.2, p, 1.0) == pytest.approx((0.96 - 0.2 - 0.09) / p.J, rel=1e-14)
    assert stage.acceleration(0.0, 1.0, 0.2, p, -1.0) == pytest.approx((0.96 - 0.2 + 0.09) / p.J, rel=1e-14)


def test_acceleration_is_eq1():
    p = stage.Y_AXIS
    v, i_q, load = 0.7, 2.0, 0.3
    friction = 0.15 - 0.06 * math.exp(-0.0049) + 0.02 * 0.7
    expected = -p.B / p.J * v + p.Kt / p.J * i_q - (load + friction) / p.J
    assert stage.acceleration(v, i_q, load, p) == pytest.approx(expected, rel=1e-13)
    assert stage.acceleration_at(p, i_q, load)(v) == stage.acceleration(v, i_q, load, p)


def test_table1_defaults():
    assert (stage.X_AXIS.J, stage.X_AXIS.B, stage.Y_AXIS.J, stage.Y_AXIS.B) == (2.9e-3, 0.1003, 2.79e-3, 0.1015)
    assert stage.X_AXIS.Kt == stage.Y_AXIS.Kt == 0.96


@pytest.mark.parametrize("bad", [dict(J=0.0), dict(vs=-1.0), dict(B=math.inf), dict(sgn_epsilon=-1e-3)])
def test_invalid_axis_parameters_are_refused(bad):
    with pytest.raises(ValueError):
        stage.X_AXIS.with_values(**bad)


@pytest.mark.parametrize("method,order", [(integrators.EULER, 1), (integrators.HEUN, 2), (integrators.RK4, 4)])
def test_integrators_reach_their_order_on_exponential_decay(method, order):
    """x' = v, v' = -v from (0, 1): v = e^-t, x = 1 - e^-t; both components converge at the method's order."""
    for component, exact in ((0, 1.0 - math.exp(-1.0)), (1, math.exp(-1.0))):
        errors = [abs(integrators.integrate(lambda v: -v, 0.0, 1.0, 1.0, h, method)[component] - exact)
                  for h in (0.1, 0.05)]
        assert math.log2(errors[0] / errors[1]) == pytest.approx(order, abs=0.15)


def test_an_unknown_integrator_is_refused():
    with pytest.raises(ValueError, match=r"unknown integrator 3; expected one of \[1, 2, 4\]"):
        integrators.rk_step(lambda v: -v, 0.0, 1.0, 0.1, 3)


def test_substep_count_does_not_round_up_exact_multiples():
    assert integrators.substep_count(2e-4, 1e-4) == 2
    assert integrators.substep_count(2.0001e-4, 1e-4) == 3
    assert integrators.substep_count(1e-6, 1e-4) == 1
