"""The execution's default instance factory: each FMU file extracted once, its instances through fmpy."""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from cosim.master.fmi.archive import FmuArchive
from cosim.master.fmi.instance import FmuInstance
from cosim.master.system import InstanceSpec


class FmuLoader:
    """Opens ``FmuInstance`` objects; every FMU is extracted into one temporary folder that ``close`` removes."""

    def __init__(self) -> None:
        self._workdir: Path | None = None
        self._archives: dict[Path, FmuArchive] = {}

    def open(self, spec: InstanceSpec) -> FmuInstance:
        if self._workdir is None:
            self._workdir = Path(tempfile.mkdtemp(prefix="cosim_"))
        key = Path(spec.fmu).resolve()
        if key not in self._archives:
            self._archives[key] = FmuArchive.open(key, self._workdir)
        return FmuInstance(spec.name, self._archives[key])

    def close(self) -> None:
        self._archives.clear()
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None
