"""Parameter and start values by FMI name, checked against each FMU's modelDescription before a run.

Each value an instance gets is checked before anything is instantiated:
- the name must exist (otherwise the closest names are offered);
- the variable must be settable before initialization: a parameter, or a
  variable with ``initial="exact"`` or ``"approx"``, and not ``constant``;
- the value's type must fit the variable's (a Real takes any number; an
  Integer a whole number; a Boolean true or false; a String text);
- a number must lie within the declared ``min`` and ``max``.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable

from cosim.errors import CosimError, close_matches
from cosim.master.fmi.archive import read_description
from cosim.master.system_spec import SystemSpec


def _number(text: str | None) -> float | None:
    return None if text is None else float(text)


def settable(variable) -> bool:
    """Whether a value may be given before initialization: a parameter or a start value, not a constant."""
    return ((variable.causality == "parameter" or variable.initial in ("exact", "approx"))
            and variable.variability != "constant")


def check_value(variable, value, where: str, settable_names: Iterable[str] = ()) -> None:
    """Refuse ``value`` for ``variable`` with a message naming ``where`` and what was expected; a variable that
    cannot be set gets the closest of ``settable_names`` (``theta[15]``, the state, offers ``theta_start[15]``)."""
    if not settable(variable):
        raise CosimError(f"{where}: {variable.name} is {variable.causality} with initial {variable.initial!r} and "
                         f"variability {variable.variability!r}; only parameters and start values can be set"
                         f"{close_matches(variable.name, settable_names)}")
    kind = variable.type
    if kind == "Real":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        expected = "a finite number"
    elif kind in ("Integer", "Enumeration"):
        ok = isinstance(value, int) and not isinstance(value, bool)
        expected = "a whole number"
    elif kind == "Boolean":
        ok = isinstance(value, bool)
        expected = "true or false"
    else:
        ok = isinstance(value, str)
        expected = "text"
    if not ok:
        raise CosimError(f"{where}: {variable.name} is {kind}; expected {expected}, found {value!r}")
    if kind in ("Real", "Integer", "Enumeration"):
        low, high = _number(variable.min), _number(variable.max)
        if (low is not None and value < low) or (high is not None and value > high):
            raise CosimError(f"{where}: {variable.name} = {value!r} is outside its declared range "
                             f"[{variable.min}, {variable.max}]")


def check_parameters(system: SystemSpec) -> dict[str, object]:
    """Every instance's values against its FMU, before anything runs; returns each instance's modelDescription."""
    descriptions: dict[Path, object] = {}
    for spec in system.instances:
        path = Path(spec.fmu)
        if path not in descriptions:
            descriptions[path] = read_description(path)
        variables = {v.name: v for v in descriptions[path].modelVariables}
        for name, value in spec.parameters.items():
            where = f"instance {spec.name!r} ({path.name})"
            if name not in variables:
                raise CosimError(f"{where}: no variable {name!r}{close_matches(name, variables)}")
            check_value(variables[name], value, where, [n for n, v in variables.items() if settable(v)])
    return {spec.name: descriptions[Path(spec.fmu)] for spec in system.instances}
