"""The execution's default instance factory: each FMU file extracted once, its instances through fmpy."""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from cosim.master.fmi.archive import FmuArchive
from cosim.master.fmi.instance import FmuInstance
from cosim.master.fmi.zip_safety import DEFAULT_MAX_UNPACKED_BYTES
from cosim.master.system import InstanceSpec


class FmuLoader:
    """Opens ``FmuInstance`` objects; every FMU is extracted into one temporary folder that ``close`` removes.

    ``max_unpacked_bytes`` bounds each FMU's unpacked size (checked before extraction and while extracting).
    """

    def __init__(self, max_unpacked_bytes: int = DEFAULT_MAX_UNPACKED_BYTES) -> None:
        self.max_unpacked_bytes = max_unpacked_bytes
        self._workdir: Path | None = None
        self._archives: dict[Path, FmuArchive] = {}

    def open(self, spec: InstanceSpec) -> FmuInstance:
        """A new instance of ``spec``; if it fails before any FMU is open, the temporary folder goes too."""
        if self._workdir is None:
            self._workdir = Path(tempfile.mkdtemp(prefix="cosim_"))
        try:
            key = Path(spec.fmu).resolve()
            if key not in self._archives:
                self._archives[key] = FmuArchive.open(Path(spec.fmu), self._workdir, self.max_unpacked_bytes)
            return FmuInstance(spec.name, self._archives[key])
        except BaseException:
            if not self._archives:
                self.close()
            raise

    def close(self) -> None:
        self._archives.clear()
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None
