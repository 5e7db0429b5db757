"""What a connection may join: variables of one type and one unit; Integer, Boolean and String values are held.

Asked by the execution as it resolves a system, and before it by a run of a scenario file, so that a
refused connection is named at its key with its line and column.
"""
from __future__ import annotations

from typing import Any

from cosim.master.declared_units import unit_of
from cosim.master.history import ZERO_ORDER_HOLD
from cosim.master.system_spec import Connection


def connection_problem(c: Connection, source: Any, target: Any) -> str | None:
    """Why ``c`` (from the model variable ``source`` to ``target``) cannot be made, or None.

    Enumeration counts as Integer; a side without a unit joins any (units are compared by name: a value
    crosses unconverted); only Real values are extrapolated, so an Integer, Boolean or String connection is
    zoh; a String (a text, carried as its code) takes no added signal either."""
    kinds = [source.type, target.type]
    first, second = ("Integer" if k == "Enumeration" else k for k in kinds)
    if first != second:
        return (f"connection {c.source} -> {c.target}: {c.source} is {kinds[0]}, {c.target} is {kinds[1]}; "
                f"a connection joins variables of the same type")
    units = [unit_of(source), unit_of(target)]
    if None not in units and units[0] != units[1]:
        return (f"connection {c.source} -> {c.target}: {c.source} is in {units[0]}, {c.target} is in {units[1]}; "
                f"a connection joins variables of the same unit (or one without a unit)")
    if first != "Real" and c.approximation != ZERO_ORDER_HOLD:
        return (f"connection {c.source} -> {c.target}: {first} values are held (zoh), not extrapolated: remove "
                f"the approximation")
    if first == "String" and c.perturbation is not None:
        return f"connection {c.source} -> {c.target}: String values are texts: no signal can be added to them"
    return None
