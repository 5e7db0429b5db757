"""A results folder holds exactly one run: written beside the target, swapped into place at the end.

``RunFolder(target)`` checks the target before anything runs (an existing
file, a folder that is not a cosim run, a parent that cannot be written),
takes a lock beside it (``.<name>.lock``, ``flock``: a second run into the
same folder is refused while one runs) and gives a new temporary folder
beside it (``.<name>.new-*``, same file system).  ``commit`` moves the old
run aside, renames the new one into place and deletes the old one, so no
file of an earlier run survives; leaving without ``commit`` removes the new
folder and leaves the target as it was.  The work folder of a run that was
killed before it committed stays, for the next run into the target to take
the cases it completed (``leftovers``: pruned to those cases when the next run starts), and goes when that one
commits.  A folder is a cosim run if it has a
``run.json``; an empty folder may be replaced too.  A symbolic link as the target is followed (the
folder it names is replaced, the link kept); a mount point is refused before the run.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import re
import shutil
import tempfile
from pathlib import Path

from cosim.atomic_files import umask
from cosim.errors import CosimError, ResultsNotWritten
from cosim.input_limits import excerpt

RUN_MARKER = "run.json"


class RunFolder:
    def __init__(self, target: Path, overwrite: bool = False) -> None:
        self.shown = Path(target)                       # as the user gave it, for messages and "wrote ..."
        self.target = real_target(target)               # the folder that is replaced: a link's target
        self.overwrite = overwrite
        self.work: Path | None = None
        self._staged: Path | None = None            # the work folder, remembered after commit
        self._lock: int | None = None
        #: the work folders of earlier runs into this target that died before they committed (killed, a power
        #: loss): a study takes the cases they completed (``earlier_run``); removed once this run commits
        self.leftovers: list[Path] = []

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
        self.leftovers = self._leftovers()
        for aside in self.target.parent.glob(f".{self.target.name}.old-*"):     # a dead commit's earlier run
            shutil.rmtree(aside, ignore_errors=True)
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
            if old is not None:
                with contextlib.suppress(OSError):
                    os.rmdir(old)                                       # empty now (else it keeps the earlier run)
            raise ResultsNotWritten(f"cannot move the results into {self.shown}: {exc.strerror}") from None
        self.work = None
        for leftover in ([old] if old is not None else []) + self.leftovers:
            shutil.rmtree(leftover, ignore_errors=True)
        self.leftovers = []

    def _leftovers(self) -> list[Path]:
        """The work folders of studies into this target that died before they committed (the lock says none is
        running), newest first, each pruned to what a study takes from it: its cases' folders that hold a
        ``run.json``, without their hidden scratch files (a worker's reserved block file).  Anything else (a
        single run's work folder, a case that never wrote its files) is removed now: it holds disk space and
        nothing the next run takes."""
        pattern = re.compile(rf"\.{re.escape(self.target.name)}\.new-[a-z0-9_]{{8}}")     # mkdtemp's names only
        found = []
        for leftover in self.target.parent.iterdir():
            if pattern.fullmatch(leftover.name) and leftover.is_dir() and not leftover.is_symlink():
                if _pruned(leftover):
                    found.append(leftover)
                else:
                    shutil.rmtree(leftover, ignore_errors=True)
        return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)

    def _release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)           # closing drops the flock
            self._lock = None


def _pruned(leftover: Path) -> bool:
    """``leftover`` with only its case folders that hold a ``run.json``, their hidden files removed; whether any
    is left."""
    kept = False
    for entry in list(leftover.iterdir()):
        if entry.is_dir() and not entry.is_symlink() and (entry / RUN_MARKER).is_file():
            for scratch in entry.glob(".*"):
                if scratch.is_file() or scratch.is_symlink():
                    scratch.unlink(missing_ok=True)
            kept = True
        elif entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
    return kept


def is_mount_point(path: Path) -> bool:
    """Whether a file system is mounted at ``path``: ``os.path.ismount``, which sees a mount of another file
    system, or a mount point in ``/proc/self/mountinfo``, which also lists a bind mount of the same one."""
    if os.path.ismount(path):
        return True
    try:
        lines = Path("/proc/self/mountinfo").read_text().splitlines()
    except OSError:
        return False
    wanted = os.path.realpath(path)
    # field 5 is the mount point, with a space, tab, newline and backslash written as octal escapes
    points = (re.sub(r"\\([0-7]{3})", lambda m: chr(int(m.group(1), 8)), line.split(" ")[4])
              for line in lines if line.count(" ") >= 4)
    return wanted in points


def real_target(target: Path) -> Path:
    """The folder a run into ``target`` replaces: ``target`` made absolute (``x/..`` is x's parent), through a
    symbolic link to its target, so the link is kept and the folder it names holds the new run."""
    target = Path(os.path.abspath(target))
    try:
        link = target.is_symlink()
    except OSError as exc:                                   # a name too long, a folder that cannot be read
        raise CosimError(f"--out {excerpt(str(target))}: {exc.strerror or exc}") from None
    if not link:
        return target
    try:
        return Path(os.path.realpath(target, strict=True))
    except FileNotFoundError:
        return Path(os.path.realpath(target))                # a dangling link: the folder it names is made
    except (OSError, RuntimeError):
        raise CosimError(f"--out {target}: a symbolic link that leads back to itself") from None


def check_target(target: Path, overwrite: bool = False) -> None:
    """Refuse, before anything runs, an output folder that a run may not replace or cannot write (a path the
    system refuses, such as one too long, is said in one line)."""
    try:
        _check_target(Path(target), overwrite)
    except OSError as exc:
        raise CosimError(f"--out {excerpt(str(target))}: {exc.strerror or exc}") from None


def _check_target(target: Path, overwrite: bool) -> None:
    given, target = target, real_target(target)
    here = Path.cwd()
    if target == here or target in here.parents:
        raise CosimError(f"--out {given}: the current folder or a folder above it cannot hold a run (a results "
                         f"folder is replaced as a whole): give a folder of its own")
    if given.is_symlink() and not target.parent.is_dir():
        raise CosimError(f"--out {given}: a symbolic link to {target}, whose folder {target.parent} does not exist")
    if target.exists() and not target.is_dir():
        raise CosimError(f"--out {given}: is a file; expected a folder (a new one, or an earlier cosim run's)")
    if target.is_dir() and is_mount_point(target):
        raise CosimError(f"--out {given}: is a mount point; a run's folder is replaced as a whole, which a mount "
                         f"point cannot be: give a folder inside it (--out {given / 'run'})")
    if target.is_dir() and not overwrite and any(target.iterdir()) and not (target / RUN_MARKER).is_file():
        raise CosimError(f"--out {given}: holds files that are not a cosim run (no {RUN_MARKER}); nothing was "
                         f"touched: give --overwrite to replace it, or choose another --out")
    writable = next(p for p in target.parents if p.exists())      # where the new folder is made
    if not os.access(writable, os.W_OK | os.X_OK):
        raise CosimError(f"--out {given}: {writable} is not writable")
