"""What the connections and the FMUs' declared output dependencies imply for the stepping order.

The variable graph has an edge from each connected output to its input, and,
inside each FMU, from an input to every output that depends on it directly
(``<ModelStructure><Outputs>``; an output without a ``dependencies``
attribute depends on every input, as FMI 2.0 says).  A cycle in it is an
algebraic loop: no stepping order resolves it, and it is refused with the
variables named.

The Gauss-Seidel order steps each instance after the instances whose outputs
it reads.  Where connections form a cycle of instances (the stage feeds the
controller, the controller the stage), the cycle is broken before an
instance whose connected outputs depend on no input: its outputs at the end
of a step do not need this step's inputs, so it goes first.
"""
from __future__ import annotations

from typing import Callable, Mapping, Sequence

from cosim.errors import CosimError
from cosim.master.system_spec import Connection, VariableRef

#: output name -> the input names it depends on directly
Dependencies = Mapping[str, Sequence[str]]


def declared_dependencies(model_description) -> dict[str, list[str]]:
    """Output -> the inputs it depends on directly, as the modelDescription declares (absent: all)."""
    inputs = [v.name for v in model_description.modelVariables if v.causality == "input"]
    return {u.variable.name: inputs if u.dependencies is None
            else [d.name for d in u.dependencies if d.causality == "input"]
            for u in model_description.outputs}


def feedthrough(dependencies: Mapping[str, Dependencies], output: VariableRef) -> list[str]:
    return list(dependencies[output.instance].get(output.variable, ()))


def find_algebraic_loop(connections: Sequence[Connection],
                        dependencies: Mapping[str, Dependencies]) -> list[str] | None:
    """The variables of one algebraic loop, in order, or None."""
    edges: dict[str, list[str]] = {}
    for c in connections:
        edges.setdefault(str(c.source), []).append(str(c.target))
    for instance, deps in dependencies.items():
        for output, inputs in deps.items():
            for i in inputs:
                edges.setdefault(f"{instance}.{i}", []).append(f"{instance}.{output}")
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in edges.get(node, ()):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for node in list(edges):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def check_no_algebraic_loop(connections: Sequence[Connection], dependencies: Mapping[str, Dependencies]) -> None:
    loop = find_algebraic_loop(connections, dependencies)
    if loop:
        raise CosimError(f"algebraic loop (direct feedthrough all the way round): {' -> '.join(loop)}; "
                         f"no stepping order resolves it")


def gauss_seidel_order(instances: Sequence[str], connections: Sequence[Connection],
                       dependencies: Mapping[str, Dependencies]) -> tuple[str, ...]:
    """Producers before consumers; cycles broken before an instance without feedthrough."""
    check_no_algebraic_loop(connections, dependencies)
    producers: dict[str, set[str]] = {name: set() for name in instances}
    for c in connections:
        if c.source.instance != c.target.instance:
            producers[c.target.instance].add(c.source.instance)
    has_feedthrough: Callable[[str], bool] = lambda name: any(
        feedthrough(dependencies, c.source) for c in connections if c.source.instance == name)
    order: list[str] = []
    remaining = list(instances)
    while remaining:
        ready = [n for n in remaining if not (producers[n] - set(order))]
        if not ready:                   # a cycle of instances: start it where no output feeds through
            ready = [n for n in remaining if not has_feedthrough(n)] or remaining
        order.append(ready[0])
        remaining.remove(ready[0])
    return tuple(order)
