"""``--set NAME=VALUE``: one option, one parser, for every command that sets a value by name.

``cosim simulate`` sets an FMU's variables by their names (``fmu_scenario.typed_value`` reads the text as the
variable's type), ``--limit`` raises an input limit.  The name is everything before the first ``=``, so a value may hold one (``--set label=a=b``);
a variable's name may hold dots and brackets (``der(x)``, ``a.b[2]``).
"""
from __future__ import annotations


def assignment(text: str, example: str = "k1=2.5") -> tuple[str, str]:
    """``NAME=VALUE`` as (name, value's text), the name stripped; a ValueError that says what was expected (with
    ``example``)."""
    name, equals, value = text.partition("=")
    if not equals or not name.strip():
        raise ValueError(f"expected NAME=VALUE (such as {example}), got {text!r}")
    return name.strip(), value
