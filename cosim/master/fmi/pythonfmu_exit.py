"""Work around pythonfmu 0.7.0's crash at process exit.

pythonfmu's export library keeps its interpreter state in a global
``shared_ptr`` and releases it twice when the process exits: once by the
static destructor and once more by the library's fini function
``finalizePythonInterpreter``, which then reads and decrements freed memory
(valgrind: invalid read in finalizePythonInterpreter, block freed in
__run_exit_handlers).  The heap corruption aborts a fraction of runs *after*
all their work is done ("corrupted double-linked list", exit code 134).  The
library cannot be unloaded earlier (GNU unique symbols make it NODELETE).

The way around it: while Python is still alive, call
``finalizePythonInterpreter`` once for every loaded pythonfmu library.  It
resets the global (the interpreter state is only a helper thread that has
already finished when Python was running before the FMU came), so both
destructors at exit find it empty.
"""
from __future__ import annotations

import atexit
import ctypes
import os
from pathlib import Path

_SYMBOL = "finalizePythonInterpreter"
_known: set[str] = set()
_installed = False


def remember(library: str | Path) -> None:
    """Note a shared library that may be a pythonfmu binary (used where /proc is missing)."""
    _known.add(str(library))
    install()


def install() -> None:
    """Register the exit hook once per process."""
    global _installed
    if not _installed:
        atexit.register(release_all)
        _installed = True


def _loaded_libraries() -> set[str]:
    paths = set(_known)
    maps = Path("/proc/self/maps")
    if maps.exists():
        for line in maps.read_text().splitlines():
            parts = line.split(maxsplit=5)
            if len(parts) == 6:
                # an FMU's extraction folder is often removed while its library stays loaded
                path = parts[5].removesuffix(" (deleted)")
                if path.endswith(".so"):
                    paths.add(path)
    return paths


def release_all() -> int:
    """Reset the interpreter state of every loaded pythonfmu library; returns how many."""
    count = 0
    mode = getattr(os, "RTLD_NOLOAD", 0) | getattr(os, "RTLD_NOW", 0)
    for path in sorted(_loaded_libraries()):
        try:
            library = ctypes.CDLL(path, mode=mode)   # RTLD_NOLOAD: only if already loaded
            finalize = getattr(library, _SYMBOL)
        except (OSError, AttributeError):
            continue
        finalize.restype = None
        finalize()
        count += 1
    return count

