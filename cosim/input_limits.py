"""What the tool lets an input be, whatever the input says: the limits are the tool's, never the file's.

A scenario file cannot raise the bound it is read under: the sizes of the files cosim reads, how far a YAML
document may grow when its aliases are followed, and how many processes a study may start at once are set here,
and a command raises one with ``--limit NAME=VALUE`` (a program with ``using``).  The limits a scenario's own
``limits:`` section sets are of another kind: how much *work* a run may ask for (``scenario/limits.py``).

| limit | default | what it bounds |
|---|---|---|
| ``scenario_bytes`` | 64 MiB | a scenario file (200,000 points are about 6 MB) |
| ``table_bytes`` | 256 MiB | a CSV table a scenario or a command reads |
| ``manifest_bytes`` | 64 MiB | a ``run.json`` that ``cosim rerun`` reads |
| ``yaml_nodes`` | 2,000,000 | the nodes of a scenario's YAML with every alias followed (200,000 points are 600,001) |
| ``workers_per_core`` | 4 | the processes a study runs at once (``--workers``), per core this process may use |

Every file is read through ``read_bounded``: it must be a regular file (a FIFO would block for ever, a device
would never end), is opened without following a FIFO's writer or blocking, and no more than its limit is read.
Messages quote an input through ``excerpt``: at most about 80 characters, control characters escaped.
"""
from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from cosim.errors import CosimError

MiB = 1 << 20
#: how much of an input a message quotes
EXCERPT_CHARACTERS = 80


@dataclass(frozen=True)
class InputLimits:
    scenario_bytes: int = 64 * MiB
    table_bytes: int = 256 * MiB
    manifest_bytes: int = 64 * MiB
    yaml_nodes: int = 2_000_000
    workers_per_core: int = 4

    def with_values(self, settings: dict[str, str]) -> InputLimits:
        """These limits with ``settings`` (name -> the text of a whole number >= 1, ``1e9`` allowed), checked."""
        names = [f.name for f in dataclasses.fields(self)]
        values = {}
        for name, text in settings.items():
            if name not in names:
                from cosim.errors import close_matches

                raise CosimError(f"--limit {name}: no such limit; the limits: {', '.join(names)}"
                                 f"{close_matches(name, names)}")
            try:
                value = float(text)
            except ValueError:
                value = float("nan")
            if not (math.isfinite(value) and value >= 1 and value == int(value) and value < 1e18):
                raise CosimError(f"--limit {name}={text}: expected a whole number >= 1")
            values[name] = int(value)
        return dataclasses.replace(self, **values)


_CURRENT: contextvars.ContextVar[InputLimits] = contextvars.ContextVar("cosim_input_limits", default=InputLimits())


def current() -> InputLimits:
    """The limits in force (the defaults, or those a command raised)."""
    return _CURRENT.get()


@contextlib.contextmanager
def using(limits: InputLimits) -> Iterator[InputLimits]:
    """``limits`` in force inside the ``with`` (a command's ``--limit``; a program's own)."""
    token = _CURRENT.set(limits)
    try:
        yield limits
    finally:
        _CURRENT.reset(token)


class InputRefused(CosimError):
    """An input cosim does not read: not a regular file, or over its limit.  ``reason`` says why without the path,
    for a message that names the file and the key itself."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def raise_hint(name: str) -> str:
    """How to raise the limit ``name``, for a message."""
    return f"--limit {name}=N raises it"


_KINDS = {stat.S_IFIFO: "a FIFO (named pipe)", stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device",
          stat.S_IFSOCK: "a socket", stat.S_IFDIR: "a folder"}


def read_bounded(path: Path, limit: str) -> bytes:
    """The bytes of the regular file ``path``, at most the limit named ``limit`` (``scenario_bytes``, ...).

    Opened with ``O_NONBLOCK`` (a FIFO's open returns at once) and checked on the open file (no race between a
    check and the read); a file that says it is small but gives more (``/proc``) is cut at the limit and refused.
    ``FileNotFoundError`` and other ``OSError`` go to the caller, which names the file and the key."""
    bound = getattr(current(), limit)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise InputRefused(f"is {_KINDS.get(stat.S_IFMT(mode), 'not a regular file')}, not a regular file")
        size = os.fstat(fd).st_size
        if size > bound:
            raise InputRefused(f"is {size:,} bytes; at most {bound:,} are read ({limit}; {raise_hint(limit)})")
        with os.fdopen(os.dup(fd), "rb") as file:
            data = file.read(bound + 1)
    finally:
        os.close(fd)
    if len(data) > bound:
        raise InputRefused(f"gives more than {bound:,} bytes ({limit}; {raise_hint(limit)})")
    return data


def excerpt(text: str, characters: int = EXCERPT_CHARACTERS) -> str:
    """``text`` as a message quotes it: control characters escaped (``\\x00``, ``\\n``), cut to about
    ``characters`` with ``...``."""
    shown = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text[:characters + 1])
    return shown[:characters] + "..." if len(shown) > characters or len(text) > characters else shown
