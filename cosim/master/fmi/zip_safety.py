"""An FMU's zip archive checked before anything is read from it, and extracted so that nothing lands outside.

An FMU is a zip file from anyone.  Its member names could point anywhere
(``/etc/...``, ``../..``, ``C:\\...``), a member could be a symbolic link that
a later write follows, and 2 MiB of zeros unpack to 2 GiB.  So every member
name is checked first, the sum of the declared sizes is held against a limit
before extraction, and the extraction counts the bytes it really writes
(a header may lie about the size).
"""
from __future__ import annotations

import re
import stat
import zipfile
import zlib
from pathlib import Path

from cosim.errors import FmuError

#: the default limit on an FMU's unpacked size: the sum of its members' sizes [bytes]
DEFAULT_MAX_UNPACKED_BYTES = 1 << 30

_CHUNK = 1 << 20
_DRIVE = re.compile(r"^[A-Za-z]:")


def open_zip(fmu: Path) -> zipfile.ZipFile:
    """The FMU's zip file; a file that is not one (or is cut short) is an FmuError naming it."""
    try:
        return zipfile.ZipFile(fmu)
    except (zipfile.BadZipFile, OSError) as exc:
        raise FmuError(f"{fmu}: not a valid FMU: cannot read it as a zip archive: {exc}") from None


def check_members(fmu: Path, archive: zipfile.ZipFile) -> None:
    """Refuse any member that could be written outside the extraction folder, or that is a symbolic link."""
    for info in archive.infolist():
        problem = _member_problem(info)
        if problem:
            raise FmuError(f"{fmu}: refused: member {info.filename!r} {problem}; "
                           f"an FMU holds only files and folders inside it")


def _member_problem(info: zipfile.ZipInfo) -> str | None:
    name = info.filename
    if name.startswith(("/", "\\")):
        return "is an absolute path"
    if _DRIVE.match(name):
        return "starts with a drive letter"
    if "\\" in name:
        return "has a backslash (zip paths use '/')"
    if ".." in name.split("/"):
        return "has a '..' component"
    if stat.S_ISLNK(info.external_attr >> 16):
        return "is a symbolic link"
    return None


def check_size(fmu: Path, archive: zipfile.ZipFile, limit: int) -> None:
    """Refuse an archive whose members declare more than ``limit`` bytes in all."""
    total = sum(info.file_size for info in archive.infolist())
    if total > limit:
        raise FmuError(f"{fmu}: refused: it unpacks to {format_bytes(total)}, over the limit of "
                       f"{format_bytes(limit)} (a scenario's limits.fmu_unpacked_bytes raises it)")


def extract(fmu: Path, archive: zipfile.ZipFile, target: Path, limit: int) -> None:
    """Extract every member under ``target`` (checked members only), stopping past ``limit`` bytes written."""
    check_members(fmu, archive)
    root = target.resolve()
    written = 0
    for info in archive.infolist():
        destination = root.joinpath(*[part for part in info.filename.split("/") if part])
        if root not in destination.parents:
            continue                                  # the archive's root folder itself ("./")
        try:
            if info.is_dir():
                destination.mkdir(parents=True, exist_ok=True)
                continue
            destination.parent.mkdir(parents=True, exist_ok=True)
            with archive.open(info) as source, open(destination, "wb") as sink:
                while chunk := source.read(_CHUNK):
                    written += len(chunk)
                    if written > limit:
                        raise FmuError(f"{fmu}: refused: it unpacks to more than {format_bytes(limit)} "
                                       f"(limits.fmu_unpacked_bytes), more than its members declare")
                    sink.write(chunk)
        except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as exc:
            raise FmuError(f"{fmu}: not a valid FMU: member {info.filename!r} cannot be read: {exc}") from None
        except OSError as exc:
            raise FmuError(f"{fmu}: cannot extract member {info.filename!r} into {target}: {exc.strerror}") from None


def format_bytes(count: int) -> str:
    """``"2048.0 MiB"``, or ``"512 bytes"`` under a MiB."""
    return f"{count / (1 << 20):.1f} MiB" if count >= 1 << 20 else f"{count} bytes"
