"""master/parameters.py: values checked against the model variables before anything runs."""
from types import SimpleNamespace

import pytest

from cosim.errors import CosimError
from cosim.master.parameters import check_value


def _variable(**kw):
    base = dict(name="v", type="Real", causality="parameter", variability="fixed", initial=None, min=None, max=None)
    return SimpleNamespace(**{**base, **kw})


def test_values_are_checked_for_type_and_declared_range():
    check_value(_variable(min="0", max="1"), 0.5, "here")
    with pytest.raises(CosimError, match=r"here: v = 2.0 is outside its declared range \[0, 1\]"):
        check_value(_variable(min="0", max="1"), 2.0, "here")
    with pytest.raises(CosimError, match="v is Integer; expected a whole number, found True"):
        check_value(_variable(type="Integer"), True, "here")
    with pytest.raises(CosimError, match="v is Boolean; expected true or false, found 1"):
        check_value(_variable(type="Boolean"), 1, "here")
    with pytest.raises(CosimError, match="only parameters and start values can be set$"):
        check_value(_variable(causality="local", variability="continuous", initial="calculated"), 1.0, "here")
    check_value(_variable(causality="local", variability="continuous", initial="exact"), 1.0, "here")   # theta[i]


def test_a_variable_that_cannot_be_set_offers_the_closest_that_can():
    state = _variable(name="theta[15]", causality="local", variability="continuous", initial="calculated")
    with pytest.raises(CosimError) as refused:
        check_value(state, 0.1, "instance 'c'", [f"theta_start[{i}]" for i in range(1, 37)] + ["k1"])
    assert str(refused.value) == ("instance 'c': theta[15] is local with initial 'calculated' and variability "
                                  "'continuous'; only parameters and start values can be set; did you mean "
                                  "theta_start[15], theta_start[5], theta_start[1]?")
