"""The FMUs' own words, saved with the run: ``fmu.log``.

Every message an instance logs goes in, one line each (a message of several
lines continues indented), with the simulation time of the step it came in,
the instance and the status.  With ``calls=True`` (``--fmi-log``) every FMI
call is written too, with its arguments and status as fmpy formats them, so a
user can send a failing run to an FMU's author.  Lines are flushed as they
are written: what an FMU said before it crashed its process is kept.  The
file is made with the first line: a run whose FMUs said nothing has none.
"""
from __future__ import annotations

from pathlib import Path

from cosim.master.fmi.heartbeat import Heartbeat


class FmuLog:
    def __init__(self, path: Path, heartbeat: Heartbeat, calls: bool = False) -> None:
        self.path = Path(path)
        self.calls = calls
        self._heartbeat = heartbeat
        self._file = None
        self._closed = False

    def message(self, instance: str, status: str, category: str, text: str) -> None:
        self._write(instance, f"[{status}] {category}: " if category else f"[{status}] ", text)

    def call(self, instance: str, text: str) -> None:
        self._write(instance, "[call] ", text)

    def _write(self, instance: str, label: str, text: str) -> None:
        if self._closed:
            return
        if self._file is None:
            self._file = open(self.path, "w", encoding="utf-8", buffering=1)
            self._file.write("# time [s]    instance    [status] category: message\n")
        lines = text.rstrip("\n").split("\n")
        self._file.write(f"{self._heartbeat.time:<13.9g} {instance}  {label}{lines[0]}\n"
                         + "".join(f"{'':14}{line}\n" for line in lines[1:]))

    def close(self) -> None:
        self._closed = True
        if self._file is not None:
            self._file.close()
            self._file = None
