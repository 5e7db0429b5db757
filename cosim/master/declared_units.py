"""The units of a system's variables, as their FMUs declare them: what a connection must agree on, what a
result column carries.

FMI 2.0 gives a Real variable's unit on the variable or, failing that, on its
declared type; Integer and Boolean variables have none.  Units are compared by
name: the master converts nothing.
"""
from __future__ import annotations

from typing import Any, Mapping

from cosim.master.system_spec import SystemSpec, VariableRef


def unit_of(variable: Any) -> str | None:
    """The unit of an fmpy ``ScalarVariable`` (its own, else its declared type's), None without one."""
    unit = getattr(variable, "unit", None)
    declared = getattr(variable, "declaredType", None)
    return unit or (getattr(declared, "unit", None) if declared is not None else None)


def column_units(system: SystemSpec, descriptions: Mapping[str, Any]) -> dict[str, str]:
    """Every column a run of ``system`` can record -> its unit: ``time`` in s, ``instance.variable`` its
    variable's, a source's column its target's.  ``descriptions``: each instance's fmpy ``ModelDescription``; no unit, no entry."""
    units = {"time": "s"}           # the master's own column
    units.update({str(VariableRef(name, v.name)): unit for name, md in descriptions.items()
                  for v in md.modelVariables if (unit := unit_of(v)) is not None})
    for source in system.sources:
        if str(source.target) in units:
            units[source.name] = units[str(source.target)]
    return units
