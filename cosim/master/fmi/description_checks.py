"""What in an FMU's modelDescription.xml breaks FMI 2.0: the problems a run warns of, and the one it refuses.

Tools export FMUs whose modelDescription breaks the schema in ways that leave them
usable (an Integer declared ``variability="continuous"``, a unit left undefined, a
missing start value): FMPy runs them with ``validate=False``, and so does the master.
``schema_problems`` lists what FMPy's validation finds (the XSD, then its own checks),
one line each, for the run to warn of and record (``run.json``: ``fmu_warnings``);
``strict_fmus: true`` in a scenario, or ``--strict-fmus``, refuses them instead.

What makes an FMU unusable is refused whatever the setting (``archive.py``): no
binary for this platform, no co-simulation, an XML that cannot be parsed, and
``fatal_problem``: no guid (fmi2Instantiate needs it), or two variables of one base
type on one value reference, each with a start value.  FMI 2.0 makes a value reference unique per base type (Real,
Integer/Enumeration, Boolean, String) except for aliases, variables of identical
value, of which at most one may have a start value (2.2.7); two settable variables
on one reference would overwrite each other's values silently.  One value reference
in two base types is allowed.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from cosim.errors import FmuError

#: the base types a value reference is unique within (an Enumeration is an Integer)
_BASE_TYPES = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean",
               "String": "String"}


def schema_problems(path: Path) -> tuple[str, ...]:
    """What FMPy's validation of ``path``'s modelDescription finds, one line each (none: it validates)."""
    from fmpy.model_description import ValidationError, read_model_description

    try:
        read_model_description(str(path), validate=True)
    except ValidationError as exc:
        return tuple(" ".join(str(problem).split()) for problem in exc.problems)
    except Exception as exc:   # noqa: BLE001 -- fmpy raises plain Exceptions; the lenient read says what is fatal
        return (" ".join(str(exc).split()),)
    return ()


def fatal_problem(md: Any) -> str | None:
    """What in a readable modelDescription makes the FMU unusable, or None: no guid, or two variables of one
    base type on one value reference, both with a start value (FMI 2.0 forbids it)."""
    if not md.guid:
        return "modelDescription.xml gives no guid, which fmi2Instantiate needs"
    seen: dict[tuple[str, int], Any] = {}
    for variable in md.modelVariables:
        if variable.start is None or variable.variability == "constant":
            continue
        key = (_BASE_TYPES.get(variable.type, variable.type), variable.valueReference)
        other = seen.setdefault(key, variable)
        if other is not variable:
            return (f"the {key[0]} variables {other.name!r} (line {other.sourceline}) and {variable.name!r} (line "
                    f"{variable.sourceline}) share value reference {key[1]}, and both have a start value: FMI 2.0 "
                    f"makes a value reference unique within a base type except for aliases, of which at most one "
                    f"has a start value")
    return None


def fmu_warnings(fmus: Mapping[str, Path], strict: bool) -> dict[str, tuple[str, ...]]:
    """Each FMU's schema problems by its file name (none: not listed), ``fmus`` by instance; ``strict``: an
    FmuError naming the first FMU that has any, each problem on its line."""
    found: dict[str, tuple[str, ...]] = {}
    for path in dict.fromkeys(Path(p) for p in fmus.values()):
        problems = schema_problems(path)
        if problems and strict:
            raise FmuError(f"{path}: modelDescription.xml breaks the FMI 2.0 schema, and strict_fmus refuses it:"
                           + "".join(f"\n  - {problem}" for problem in problems))
        if problems:
            found[str(path)] = problems
    return found


def warning_lines(warnings: Mapping[str, tuple[str, ...]]) -> list[str]:
    """``fmu_warnings``' findings as a run prints them: one headline per FMU, a line per problem."""
    lines = []
    for path, problems in warnings.items():
        lines.append(f"warning: {path}: modelDescription.xml breaks the FMI 2.0 schema; run as FMPy runs it "
                     f"(strict_fmus: true, or --strict-fmus, refuses it):")
        lines += [f"  - {problem}" for problem in problems]
    return lines
