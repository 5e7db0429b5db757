"""How a reader names the file it reads: a sweep case adds its label after the path."""
from __future__ import annotations

from pathlib import Path

CASE_SUFFIX = " (sweep case "


def case_file(path: Path, case: str | None) -> str:
    """The name errors give: the path, and for a sweep case its label."""
    return str(path) if case is None else f"{path}{CASE_SUFFIX}{case})"


def scenario_file(file: str) -> Path:
    """The scenario file a reader's ``file`` names; paths in the scenario are relative to its folder."""
    return Path(file.split(CASE_SUFFIX, 1)[0])
