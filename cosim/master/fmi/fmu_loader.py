"""The execution's default instance factory: each FMU file extracted once, its instances through fmpy."""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from cosim.master.fmi.archive import FmuArchive
from cosim.master.fmi.fmu_log import FmuLog
from cosim.master.fmi.heartbeat import Heartbeat
from cosim.master.fmi.instance import FmuInstance
from cosim.master.fmi.zip_safety import DEFAULT_MAX_UNPACKED_BYTES
from cosim.master.system_spec import InstanceSpec


class FmuLoader:
    """Opens ``FmuInstance`` objects; every FMU is extracted into one temporary folder that ``close`` removes.

    ``heartbeat``: where the instances announce their calls (a supervised worker's shared one);
    ``fmu_log``: where their messages are saved (``fmu.log``); ``max_unpacked_bytes`` bounds each FMU's
    unpacked size (checked before extraction and while extracting).
    """

    def __init__(self, heartbeat: Heartbeat | None = None, fmu_log: FmuLog | None = None,
                 max_unpacked_bytes: int = DEFAULT_MAX_UNPACKED_BYTES) -> None:
        self.fmu_log = fmu_log
        self.max_unpacked_bytes = max_unpacked_bytes
        self._workdir: Path | None = None
        self._archives: dict[Path, FmuArchive] = {}
        self.heartbeat = heartbeat if heartbeat is not None else Heartbeat()
        #: every instance opened, by name (kept after ``close``: their call statistics)
        self.instances: dict[str, FmuInstance] = {}

    def open(self, spec: InstanceSpec) -> FmuInstance:
        """A new instance of ``spec``; if it fails before any FMU is open, the temporary folder goes too."""
        if self._workdir is None:
            self._workdir = Path(tempfile.mkdtemp(prefix="cosim_"))
        try:
            key = Path(spec.fmu).resolve()
            if key not in self._archives:
                self.heartbeat.call = 0          # extracting is the master's work, not the previous instance's call
                self._archives[key] = FmuArchive.open(Path(spec.fmu), self._workdir, self.max_unpacked_bytes)
            instance = FmuInstance(spec.name, self._archives[key], self.heartbeat, self.fmu_log)
        except BaseException:
            if not self._archives:
                self.close()
            raise
        self.instances[spec.name] = instance
        return instance

    def close(self) -> None:
        self._archives.clear()
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None
