"""Temporary folders that say whose they are, so that what a killed process leaves is cleaned by the next one.

A supervised run extracts its FMUs into a scratch folder, a study's forkserver keeps its socket in one, a Dask
LocalCluster its workers' files.  A process killed by SIGKILL removes none of them.  Each is made by
``owned_folder``: ``<temp dir>/<prefix><pid>_XXXXXXXX`` (the pid is for a person reading the folder), holding
``.owner.lock``, on which its process keeps an ``flock`` until ``release`` (or its death: the kernel drops the lock
of a dead process, whatever its pid is reused for); it is locked before it appears under that name.  ``remove_dead`` removes every folder of a prefix whose lock
it can take: their owners are gone.
"""
from __future__ import annotations

import fcntl
import os
import shutil
import tempfile
from pathlib import Path

LOCK = ".owner.lock"
#: every folder this process owns -> the file descriptor holding its lock
_OWNED: dict[Path, int] = {}


def owned_folder(prefix: str, parent: Path | None = None) -> Path:
    """A new folder under ``parent`` (default: the temp dir), locked by this process until ``release``; the dead
    owners' folders of the same prefix there are removed first."""
    parent = Path(parent or tempfile.gettempdir())
    remove_dead(prefix, parent)
    while True:
        # made and locked under a hidden name that no ``remove_dead`` looks at, then renamed into view: a cleaner
        # never sees one of these folders unlocked
        staging = Path(tempfile.mkdtemp(prefix=f".{prefix}{os.getpid()}_", dir=parent))
        fd = os.open(staging / LOCK, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o600)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        folder = parent / staging.name[1:]
        try:
            os.rename(staging, folder)          # refused onto another's folder (never empty: it has its lock)
        except OSError:
            os.close(fd)
            shutil.rmtree(staging, ignore_errors=True)
            continue
        _OWNED[folder] = fd
        return folder


def release(folder: Path) -> None:
    """The folder removed and its lock dropped (a folder this process does not own is only removed)."""
    folder = Path(folder)
    shutil.rmtree(folder, ignore_errors=True)
    fd = _OWNED.pop(folder, None)
    if fd is not None:
        os.close(fd)


def remove_dead(prefix: str, parent: Path | None = None) -> list[Path]:
    """Remove every ``prefix*`` folder under ``parent`` whose owner is gone (its lock is free); the folders
    removed.  A folder with no lock file is left alone: it is not one of these."""
    removed = []
    parent = Path(parent or tempfile.gettempdir())
    try:
        candidates = [p for p in parent.glob(f"{prefix}*") if p.is_dir() and p not in _OWNED]
    except OSError:
        return removed
    for folder in candidates:
        try:
            fd = os.open(folder / LOCK, os.O_RDWR | getattr(os, "O_CLOEXEC", 0))
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue                         # alive
        shutil.rmtree(folder, ignore_errors=True)      # holding the lock, so no other cleaner takes it meanwhile
        os.close(fd)
        removed.append(folder)
    return removed
