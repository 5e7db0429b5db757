"""A results folder holds exactly one run: written beside the target, swapped into place at the end.

``RunFolder(target)`` checks the target before anything runs (an existing
file, a folder that is not a cosim run, a parent that cannot be written),
takes a lock beside it (``.<name>.lock``, ``flock``: a second run into the
same folder is refused while one runs) and gives a new temporary folder
beside it (``.<name>.new-*``, same file system).  ``commit`` moves the old
run aside, renames the new one into place and deletes the old one, so no
file of an earlier run survives; leaving without ``commit`` removes the new
folder and leaves the target as it was.  A folder is a cosim run if it has a
``run.json``; an empty folder may be replaced too.
"""
from __future__ import annotations

import fcntl
import os
import shutil
import tempfile
from pathlib import Path

from cosim.atomic_files import umask
from cosim.errors import CosimError, ResultsNotWritten

RUN_MARKER = "run.json"


class RunFolder:
    def __init__(self, target: Path, overwrite: bool = False) -> None:
        self.shown = Path(target)                       # as the user gave it, for messages and "wrote ..."
        self.target = Path(os.path.abspath(target))     # "x/.." is x's parent: the folder that is replaced
        self.overwrite = overwrite
        self.work: Path | None = None
        self._staged: Path | None = None            # the work folder, remembered after commit
        self._lock: int | None = None

    def __enter__(self) -> "RunFolder":
        check_target(self.shown, self.overwrite)
        parent = self.target.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self._lock = os.open(parent / f".{self.target.name}.lock", os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise CosimError(f"--out {self.shown}: cannot write into {parent}: {exc.strerror}") from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._release()
            raise CosimError(f"--out {self.shown}: another cosim run is writing into it (lock "
                             f"{parent / f'.{self.target.name}.lock'}); wait for it or choose another --out") from None
        self._remove_leftovers()
        try:
            self.work = self._staged = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.new-", dir=parent))
            os.chmod(self.work, 0o777 & ~umask())     # mkdtemp makes it 0700; a results folder is as any other
        except OSError as exc:
            self._release()
            raise CosimError(f"--out {self.shown}: cannot write into {parent}: {exc.strerror}") from None
        return self

    def __exit__(self, *exc) -> None:
        if self.work is not None:
            shutil.rmtree(self.work, ignore_errors=True)
            self.work = None
        self._release()

    def path(self, written: Path) -> Path:
        """Where a file written into the work folder is once committed."""
        return self.shown / Path(written).relative_to(self._staged)

    def commit(self) -> None:
        """Replace the target by the work folder (the old run, if any, is deleted)."""
        old = None
        try:
            if self.target.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.old-", dir=self.target.parent))
                os.replace(self.target, old / self.target.name)
            os.replace(self.work, self.target)
        except OSError as exc:
            if old is not None and not self.target.exists():
                os.replace(old / self.target.name, self.target)         # the earlier run back in place
            raise ResultsNotWritten(f"cannot move the results into {self.shown}: {exc.strerror}") from None
        self.work = None
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def _remove_leftovers(self) -> None:
        """Folders of runs into this target that died before they finished (the lock says none is running)."""
        for prefix in (f".{self.target.name}.new-", f".{self.target.name}.old-"):
            for leftover in self.target.parent.glob(prefix + "*"):
                shutil.rmtree(leftover, ignore_errors=True)

    def _release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)           # closing drops the flock
            self._lock = None


def check_target(target: Path, overwrite: bool = False) -> None:
    """Refuse, before anything runs, an output folder that a run may not replace or cannot write."""
    given, target = Path(target), Path(os.path.abspath(target))
    here = Path.cwd()
    if target == here or target in here.parents:
        raise CosimError(f"--out {given}: the current folder or a folder above it cannot hold a run (a results "
                         f"folder is replaced as a whole): give a folder of its own")
    if target.exists() and not target.is_dir():
        raise CosimError(f"--out {given}: is a file; expected a folder (a new one, or an earlier cosim run's)")
    if target.is_dir() and not overwrite and any(target.iterdir()) and not (target / RUN_MARKER).is_file():
        raise CosimError(f"--out {given}: holds files that are not a cosim run (no {RUN_MARKER}); nothing was "
                         f"touched: give --overwrite to replace it, or choose another --out")
    writable = next(p for p in target.parents if p.exists())      # where the new folder is made
    if not os.access(writable, os.W_OK | os.X_OK):
        raise CosimError(f"--out {given}: {writable} is not writable")
