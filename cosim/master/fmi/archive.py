"""An FMI 2.0 co-simulation FMU read and extracted once, shared by all its instances."""
from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from cosim.errors import FmuError, close_matches


@dataclass
class FmuArchive:
    """A read and extracted FMI 2.0 co-simulation FMU."""

    path: Path
    model_description: object
    unzip_dir: Path
    variables: dict = field(default_factory=dict)

    @classmethod
    def open(cls, path: Path, extract_to: Path) -> "FmuArchive":
        from fmpy import extract, read_model_description

        path = Path(path)
        if not path.is_file():
            raise FmuError(f"FMU not found: {path} (run `cosim build-fmus` to build the project's FMUs)")
        try:
            md = read_model_description(str(path), validate=True)
        except Exception as exc:  # fmpy raises plain Exceptions for invalid files
            raise FmuError(f"{path}: not a valid FMU: {exc}") from None
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise FmuError(f"{path}: expected an FMI 2.0 co-simulation FMU, "
                           f"found FMI {md.fmiVersion} without co-simulation" if md.coSimulation is None
                           else f"{path}: expected FMI 2.0, found FMI {md.fmiVersion}")
        unzip_dir = Path(extract(str(path), unzipdir=tempfile.mkdtemp(prefix=path.stem + "_", dir=extract_to)))
        return cls(path, md, unzip_dir, {v.name: v for v in md.modelVariables})

    def variable(self, name: str, instance: str):
        try:
            return self.variables[name]
        except KeyError:
            raise FmuError(f"instance {instance!r} ({self.path.name}) has no variable "
                           f"{name!r}{close_matches(name, self.variables)}") from None
