"""master/algorithms/fixed_step.py on mock instances: Jacobi and Gauss-Seidel, single- and multi-rate.

The analytic reference is the harmonic oscillator p' = v, v' = -p split into
two integrators: p = cos t, v = -sin t.
"""
import math

import numpy as np
import pytest

from cosim.errors import CosimError
from cosim.master.algorithms.fixed_step import GaussSeidel, Jacobi, make_algorithm
from cosim.master.observers import RecordingObserver
from cosim.master.system_spec import Connection, InstanceSpec, Source, SystemSpec, VariableRef
from cosim.models.signals import Constant

from .mock_instance import mock_execution, oscillator, oscillator_error


def run(system, base, coupling, duration=2.0):
    recorder = RecordingObserver()
    with mock_execution(system, base, make_algorithm(coupling), stop_time=duration, observers=[recorder]) as ex:
        ex.run_until(duration)
    return recorder.to_dataframe()


def orders(errors):
    return [math.log(a / b) / math.log(2.0) for a, b in zip(errors, errors[1:])]


@pytest.mark.parametrize("coupling", ["jacobi", "gauss-seidel"])
def test_linear_and_quadratic_extrapolation_raise_the_order_to_two(coupling):
    """Zero-order hold is first order; a held mean of the line is second order.

    The quadratic is no better here: the first step has one sample only and is
    taken with a hold, whose O(h^2) error caps the global order at 2.
    """
    errors = {order: [oscillator_error(run(oscillator(order), h, coupling)) for h in (0.02, 0.01, 0.005)]
              for order in (0, 1, 2)}
    assert all(0.9 < p < 1.1 for p in orders(errors[0]))
    for order in (1, 2):
        assert all(1.9 < p < 2.1 for p in orders(errors[order])), (order, errors[order])
        assert errors[order][-1] < errors[0][-1] / 50


@pytest.mark.parametrize("coupling, hold_order", [("jacobi", 1), ("gauss-seidel", 2)])
def test_multi_rate_convergence_and_linear_extrapolation(coupling, hold_order):
    """p at h, v at 2h: the slow v is approximated at each of p's steps.

    Jacobi with a hold is first order and linear extrapolation makes it second.
    Gauss-Seidel is second order with a hold already: v steps after p's first
    half step and so reads p at the midpoint of its own step, and p's second
    half step reads v's new value.  Compared where both have a communication
    point (every 2h): between them the recorded v is its last sample, held.
    """
    by_order = {}
    for order in (0, 1):
        by_order[order] = [oscillator_error(run(oscillator(order, v_step=2 * h), h, coupling).iloc[::2])
                           for h in (0.01, 0.005, 0.0025)]
    assert all(hold_order - 0.1 < p < hold_order + 0.15 for p in orders(by_order[0])), by_order
    assert all(1.85 < p < 2.15 for p in orders(by_order[1])), by_order


def test_the_slow_instance_steps_once_per_ratio_and_holds_its_output_between():
    frame = run(oscillator(v_step=3e-3), 1e-3, "jacobi", duration=0.6)
    v = frame["v.x"].to_numpy()
    changes = np.flatnonzero(np.diff(v)) + 1            # ticks at which v's output is new
    assert np.array_equal(changes, np.arange(3, 601, 3))
    with pytest.raises(CosimError, match="not a whole number of every instance's step"):
        run(oscillator(v_step=3e-3), 1e-3, "jacobi", duration=0.601)


def test_jacobi_feeds_the_values_of_the_step_start_and_gauss_seidel_the_newest():
    """A chain a -> b of integrators with gain 1 fed u = 1: a.x = t; b reads a.x."""
    fmu = "Integrator.fmu"
    system = SystemSpec((InstanceSpec("a", fmu), InstanceSpec("b", fmu)),
                        (Connection(VariableRef("a", "x"), VariableRef("b", "u")),),
                        (Source("one", VariableRef("a", "u"), Constant(1.0)),))
    fed = {}
    for algorithm in (Jacobi(), GaussSeidel()):
        with mock_execution(system, 0.1, algorithm, stop_time=0.3) as ex:
            ex.run_until(0.3)
            fed[algorithm.name] = [s.inputs["u"] for s in ex._factory.opened["b"].steps]
    assert fed["jacobi"] == pytest.approx([0.0, 0.1, 0.2])
    assert fed["gauss-seidel"] == pytest.approx([0.1, 0.2, 0.3])


def test_a_gauss_seidel_order_must_name_every_instance_once():
    with pytest.raises(CosimError, match="must name every instance exactly once"):
        with mock_execution(oscillator(), 0.1, GaussSeidel(["p", "p"])):
            pass
    algorithm = GaussSeidel()
    with mock_execution(oscillator(), 0.1, algorithm):
        assert algorithm.order == ("p", "v")              # both outputs are states: declared order


def test_an_unknown_coupling_is_refused():
    with pytest.raises(CosimError, match="unknown coupling 'fast'"):
        make_algorithm("fast")
