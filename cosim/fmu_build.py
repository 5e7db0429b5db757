"""Build the project's FMUs from the slave sources in ``fmus/`` with pythonfmu.

Each slave ``fmus/<name>_slave.py`` is staged with a helper package
``<name>_slave_lib`` (a copy of ``cosim.models`` plus ``fmus/slave_support.py``),
so every module an FMU brings has a name unique to that FMU: pythonfmu FMUs
share one interpreter and ``sys.modules`` per process (pythonfmu #228).
The archive pythonfmu writes is then made reproducible: a GUID derived from
the content, no generation timestamp, sorted entries with fixed dates.
"""
from __future__ import annotations

import hashlib
import io
import shutil
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

from cosim.errors import FmuError
from cosim.fmu_guard import guarded_binaries

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_DIR = PACKAGE_DIR.parent
SLAVE_DIR = REPO_DIR / "fmus"
DEFAULT_FMU_DIR = REPO_DIR / "build" / "fmus"
_GUID_NAMESPACE = uuid.UUID("5b7f3f59-2c1e-4c84-9a07-8f3e0d7b6a11")
#: every archive entry's date, so that two builds give the same bytes
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class FmuSource:
    model_name: str
    slave_file: str
    directory: Path = SLAVE_DIR


FMU_SOURCES: tuple[FmuSource, ...] = (
    FmuSource("XYStage", "xystage_slave.py"),
    FmuSource("AdaptiveFuzzyController", "afc_slave.py"),
    FmuSource("TrajectoryGenerator", "trajectory_slave.py"),
    FmuSource("PidController", "pid_slave.py"),
)


def fmu_path(model_name: str, fmu_dir: Path = DEFAULT_FMU_DIR) -> Path:
    return Path(fmu_dir) / f"{model_name}.fmu"


def stage_slave(source: FmuSource, staging: Path) -> Path:
    """Copy the slave and its helper package into ``staging``; returns the slave's script there.

    The script defines the slave's class itself.  pythonfmu 0.7.0's runtime executes it anew at every
    fmi2Instantiate and keeps the class each execution makes (about 17 to 30 kB per instantiation); a script
    that binds one class made once per process, or that subclasses one, crashes the runtime after a few
    instantiations (findClass: "bad argument to internal function", then SIGSEGV): it releases references it does
    not own to the classes of the slave's MRO, which each kept class's own references make up for."""
    slave = Path(source.directory) / source.slave_file
    if not slave.is_file():
        raise FmuError(f"slave source {slave} not found; cosim must be installed from a checkout "
                       f"(pip install -e .) so that fmus/ is beside the cosim package")
    shutil.copy2(slave, staging / slave.name)
    lib = staging / f"{slave.stem}_lib"
    shutil.copytree(PACKAGE_DIR / "models", lib / "models", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy2(SLAVE_DIR / "slave_support.py", lib / "support.py")
    (lib / "__init__.py").write_text(f'"""Helpers bundled with the {source.model_name} FMU."""\n')
    return staging / slave.name


def build_fmu(source: FmuSource, dest_dir: Path = DEFAULT_FMU_DIR) -> Path:
    """Build one FMU into ``dest_dir`` and return its path."""
    from pythonfmu import FmuBuilder

    dest_dir = Path(dest_dir)
    dest_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cosim_build_") as tmp:
        staging = Path(tmp) / "src"
        staging.mkdir()
        script = stage_slave(source, staging)
        raw = FmuBuilder.build_FMU(script, dest=Path(tmp) / "out", project_files=[script.parent / f"{script.stem}_lib"],
                                   canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        target = fmu_path(source.model_name, dest_dir)
        _write_reproducible(Path(raw), target)
    _forget_modules(script.stem)
    return target


def _forget_modules(stem: str) -> None:
    """Drop the staged modules pythonfmu imported, so a rebuild reads the sources again."""
    for name in [m for m in sys.modules if m == stem or m.split(".")[0] == f"{stem}_lib"]:
        del sys.modules[name]


def build_all(dest_dir: Path = DEFAULT_FMU_DIR) -> list[Path]:
    return [build_fmu(source, dest_dir) for source in FMU_SOURCES]


def _check_variabilities(root: ElementTree.Element, name: str) -> None:
    """fmpy refuses non-Real variables that have no explicit variability."""
    for sv in root.find("ModelVariables"):
        if sv[0].tag != "Real" and sv.get("variability") is None:
            raise FmuError(f"{name}: variable {sv.get('name')!r} of type {sv[0].tag} needs an explicit variability")


def _check_names(root: ElementTree.Element, name: str) -> None:
    """Names map onto a tree (``x.T_L`` a leaf under ``x``): no variable's name is another's prefix at a dot."""
    names = {sv.get("name") for sv in root.find("ModelVariables")}
    for variable in sorted(names):
        parts = variable.split(".")
        for k in range(1, len(parts)):
            if ".".join(parts[:k]) in names:
                raise FmuError(f"{name}: variable {'.'.join(parts[:k])!r} is both a variable and the prefix of "
                               f"{variable!r}; rename one so that the names form a tree")


def write_entry(archive: zipfile.ZipFile, name: str, data: bytes) -> None:
    """One compressed entry with a fixed date and mode: the archive's bytes depend on the contents only."""
    info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = 0o644 << 16
    archive.writestr(info, data)


def _write_reproducible(raw: Path, target: Path) -> None:
    with zipfile.ZipFile(raw) as zin:
        entries = {info.filename: zin.read(info) for info in zin.infolist() if not info.is_dir()}
    root = ElementTree.fromstring(entries.pop("modelDescription.xml"))
    _check_variabilities(root, target.name)
    _check_names(root, target.name)
    entries.update(guarded_binaries(root, entries, root.find("CoSimulation").get("modelIdentifier")))
    root.attrib.pop("generationDateAndTime", None)
    root.set("guid", "")
    digest = hashlib.sha256()
    for name in sorted(entries):
        digest.update(name.encode() + b"\0" + hashlib.sha256(entries[name]).digest())
    ElementTree.indent(root, "  ")
    digest.update(ElementTree.tostring(root))
    root.set("guid", "{" + str(uuid.uuid5(_GUID_NAMESPACE, digest.hexdigest())) + "}")
    entries["modelDescription.xml"] = (b'<?xml version="1.0" encoding="UTF-8"?>\n'
                                       + ElementTree.tostring(root, encoding="utf-8") + b"\n")
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zout:
        for name in sorted(entries):
            write_entry(zout, name, entries[name])
    tmp = target.with_suffix(".fmu.tmp")
    tmp.write_bytes(buffer.getvalue())
    tmp.replace(target)
