"""An FMI 2.0 co-simulation FMU read and extracted once, shared by all its instances.

Everything that can be wrong with the file is found here, before any FMI
call, and said as an ``FmuError`` naming the file: not a zip, an unsafe or
oversized archive (``zip_safety.py``), no or unparsable ``modelDescription.xml``,
another FMI version, no co-simulation, no binary for this platform, two variables
on one value reference of one base type (``description_checks.py``; a breach of the
schema that leaves the FMU usable is a warning there, not an error here).
"""
from __future__ import annotations

import shutil
import tempfile
import xml.etree.ElementTree as ElementTree
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from cosim.errors import FmuError, close_matches
from cosim.master.fmi import zip_safety
from cosim.master.fmi.description_checks import fatal_problem
from cosim.master.fmi.zip_safety import DEFAULT_MAX_UNPACKED_BYTES

_DESCRIPTION = "modelDescription.xml"


def read_description(path: Path, max_unpacked_bytes: int | None = None):
    """fmpy's ``ModelDescription`` of an FMI 2.0 co-simulation FMU, from an archive whose members are safe
    (and, given a limit, whose unpacked size is within it: checked before the XML is parsed).  Read as FMPy
    reads it with ``validate=False``: a description that breaks the schema but can be read is returned
    (``description_checks.schema_problems`` says how it breaks it), one that makes the FMU unusable refused."""
    from fmpy import read_model_description

    path = Path(path)
    if not path.is_file():
        raise FmuError(f"FMU not found: {path} (run `cosim build-fmus` to build the project's FMUs)")
    with zip_safety.open_zip(path) as archive:
        zip_safety.check_members(path, archive)
        if max_unpacked_bytes is not None:
            zip_safety.check_size(path, archive, max_unpacked_bytes)
        version = _fmi_version(path, archive)
    if version != "2.0":
        raise FmuError(f"{path}: expected FMI 2.0, found " + (f"FMI {version}" if version else "no fmiVersion"))
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain Exceptions for invalid files
        raise FmuError(f"{path}: not a valid FMU: {' '.join(str(exc).split())}") from None
    if md.coSimulation is None:
        raise FmuError(f"{path}: expected an FMI 2.0 co-simulation FMU, found model exchange only")
    problem = fatal_problem(md)
    if problem:
        raise FmuError(f"{path}: not a valid FMU: {problem}")
    return md


def _fmi_version(path: Path, archive: zipfile.ZipFile) -> str | None:
    """The root element's ``fmiVersion``, read before fmpy validates against that version's schema."""
    try:
        with archive.open(_DESCRIPTION) as xml:
            _, root = next(ElementTree.iterparse(xml, events=("start",)))
    except KeyError:
        raise FmuError(f"{path}: not a valid FMU: no {_DESCRIPTION} at the top of the archive") from None
    except (ElementTree.ParseError, StopIteration) as exc:
        raise FmuError(f"{path}: not a valid FMU: {_DESCRIPTION} is not XML: {exc}") from None
    except (zipfile.BadZipFile, EOFError, OSError) as exc:
        raise FmuError(f"{path}: not a valid FMU: {_DESCRIPTION} cannot be read: {exc}") from None
    return root.get("fmiVersion")


def binary_member(md) -> str:
    """The archive member fmpy loads on this platform: ``binaries/linux64/<modelIdentifier>.so`` here."""
    from fmpy import platform, sharedLibraryExtension

    return f"binaries/{platform}/{md.coSimulation.modelIdentifier}{sharedLibraryExtension}"


def _check_binary(path: Path, names: list[str], md) -> str:
    expected = binary_member(md)
    if expected in names:
        return expected
    found: dict[str, list[str]] = {}
    for name in names:
        parts = name.split("/")
        if len(parts) == 3 and parts[0] == "binaries" and parts[2]:
            found.setdefault(parts[1], []).append(parts[2])
    has = ("; the FMU has binaries for " + ", ".join(f"{p} ({', '.join(files)})" for p, files in found.items())
           if found else "; the FMU has no binaries")
    raise FmuError(f"{path}: no binary for this platform: expected {expected}{has}")


@dataclass
class FmuArchive:
    """A read and extracted FMI 2.0 co-simulation FMU."""

    path: Path
    model_description: object
    unzip_dir: Path
    binary: str                                  # the shared library's member name
    variables: dict = field(default_factory=dict)

    @classmethod
    def open(cls, path: Path, extract_to: Path,
             max_unpacked_bytes: int = DEFAULT_MAX_UNPACKED_BYTES) -> "FmuArchive":
        """Check and extract ``path`` into a new folder under ``extract_to`` (removed again if anything fails)."""
        path = Path(path)
        md = read_description(path, max_unpacked_bytes=max_unpacked_bytes)
        with zip_safety.open_zip(path) as archive:
            binary = _check_binary(path, archive.namelist(), md)
            unzip_dir = Path(tempfile.mkdtemp(prefix=path.stem + "_", dir=extract_to))
            try:
                zip_safety.extract(path, archive, unzip_dir, max_unpacked_bytes)
            except BaseException:
                shutil.rmtree(unzip_dir, ignore_errors=True)
                raise
        return cls(path, md, unzip_dir, binary, {v.name: v for v in md.modelVariables})

    def variable(self, name: str, instance: str):
        try:
            return self.variables[name]
        except KeyError:
            raise FmuError(f"instance {instance!r} ({self.path.name}) has no variable "
                           f"{name!r}{close_matches(name, self.variables)}") from None
