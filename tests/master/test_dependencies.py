"""master/algorithms/dependencies.py: the Gauss-Seidel order and algebraic loops."""
import pytest

from cosim.errors import CosimError
from cosim.master.algorithms.dependencies import find_algebraic_loop, gauss_seidel_order
from cosim.master.system_spec import Connection, VariableRef


def _c(a: str, b: str) -> Connection:
    return Connection(VariableRef(*a.split(".")), VariableRef(*b.split(".")))


def test_gauss_seidel_order_puts_producers_first_and_breaks_cycles_at_a_state_output():
    deps = {"ctrl": {"u": ["y"]}, "plant": {"y": []}, "filter": {"z": ["u"]}}
    connections = [_c("ctrl.u", "filter.u"), _c("plant.y", "ctrl.y"), _c("filter.z", "plant.u")]
    assert gauss_seidel_order(["ctrl", "filter", "plant"], connections, deps) == ("plant", "ctrl", "filter")
    chain = {"a": {"o": []}, "b": {"o": ["i"]}, "c": {"o": ["i"]}}
    assert gauss_seidel_order(["c", "b", "a"], [_c("a.o", "b.i"), _c("b.o", "c.i")], chain) == ("a", "b", "c")


def test_an_algebraic_loop_is_found_and_named_and_gauss_seidel_refuses_it():
    deps = {"a": {"y": ["u"]}, "b": {"y": ["u"]}}
    connections = [_c("a.y", "b.u"), _c("b.y", "a.u")]
    loop = find_algebraic_loop(connections, deps)
    assert loop[0] == loop[-1] and set(loop) == {"a.y", "b.u", "b.y", "a.u"}
    with pytest.raises(CosimError, match=r"algebraic loop .*a\.y.*b\.u"):
        gauss_seidel_order(["a", "b"], connections, deps)
    assert find_algebraic_loop(connections, {"a": {"y": []}, "b": {"y": ["u"]}}) is None
