"""The run manifest in ``run.json``: everything a run depended on, so it can be told apart and repeated.

Two runs that differ in any input differ here: the scenario file (its SHA-256
and its text), the scenario as resolved (defaults and command-line overrides
applied, so ``--sgn-epsilon`` shows), each FMU (SHA-256, GUID, model name and
generation tool), the software (Python, cosim and its git commit, fmpy,
pythonfmu, numpy, scipy, pandas), the platform, and how the run was asked for
(co-simulation or monolithic with its solver, the options).  ``cosim rerun``
repeats a run from it (``cosim.runs.rerun``).
"""
from __future__ import annotations

import dataclasses
import datetime
import functools
import hashlib
import importlib.metadata
import json
import math
import os
import platform
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any, Sequence
from xml.etree import ElementTree

import numpy as np

from cosim.master.system_spec import SystemSpec
from cosim.runs.run_options import RunOptions
from cosim.scenario.settings import Scenario
from cosim.xy.xy_system import build_system

#: the distributions whose versions a manifest records
PACKAGES = ("fmpy", "pythonfmu", "numpy", "scipy", "pandas")
#: a longer list of numbers (a table's samples) is recorded by its length and SHA-256
MAX_LISTED_NUMBERS = 64
GIT_TIMEOUT_S = 5.0


def utc_now() -> str:
    """The time now, ISO 8601 in UTC to the millisecond."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds")


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def fmu_identities(scenario: Scenario, options: RunOptions) -> list[dict[str, Any]]:
    """Each FMU that a run of ``scenario`` with ``options`` loads, identified before it runs (a file replaced while
    the run goes on does not change what the manifest says the run used)."""
    if options.monolithic:
        return []
    return [fmu_identity(i.name, i.fmu) for i in build_system(scenario, options.fmu_folder).instances]


def build_manifest(scenario: Scenario, fmus: list[dict[str, Any]], options: RunOptions, started: str,
                   ended: str, status: str) -> dict[str, Any]:
    """The manifest of a run of ``scenario`` with the FMUs ``fmus`` (``fmu_identity`` each; none for a monolithic
    run) and the ``options``, between ``started`` and ``ended`` (``utc_now``)."""
    text = scenario.source
    return {
        "kind": "monolithic" if options.monolithic else "co-simulation",
        "solver": ({"method": options.method, "rtol": options.rtol, "atol": options.atol} if options.monolithic
                   else None),
        "scenario": {"file": os.path.abspath(scenario.path), "case": scenario.name if scenario.case_values else None,
                     "sha256": sha256_bytes(text.encode("utf-8")) if text is not None else None,
                     "text": text, "resolved": resolved(scenario)},
        "overrides": options.overrides(),
        "options": options.as_manifest(),
        "fmus": fmus,
        "software": software(),
        "started": started, "ended": ended, "status": status,
    }


def case_key(scenario: Scenario, fmus: Sequence[dict[str, Any]], options: RunOptions,
             times: np.ndarray | None = None) -> str:
    """SHA-256 of what a case's results depend on: the case as resolved, each FMU's SHA-256, the options that
    change results (``RunOptions.keyed``), the versions of cosim and its packages, and the times a monolithic case
    is solved at.  A resumed study reuses a case only if it is equal."""
    versions = software()
    data = {"scenario": resolved(scenario), "fmus": [f.get("sha256") for f in fmus], "options": options.keyed(),
            "cosim": versions["cosim"]["version"], "packages": versions["packages"],
            "times": None if times is None else hashlib.sha256(np.ascontiguousarray(times).tobytes()).hexdigest()}
    if isinstance(scenario.setup, SystemSpec) or fmus:
        data["scenario"] = _without_fmu_paths(data["scenario"])
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def _without_fmu_paths(value: Any) -> Any:
    """The resolved scenario without where its FMUs lie (their SHA-256 says what they are)."""
    if isinstance(value, dict):
        return {k: _without_fmu_paths(v) for k, v in value.items() if k not in ("fmu", "fmu_dir")}
    if isinstance(value, list):
        return [_without_fmu_paths(v) for v in value]
    return value


def resolved(scenario: Scenario) -> dict[str, Any]:
    """The scenario as the run used it, as plain JSON data: every setting and signal, defaults included."""
    return plain(scenario)


def plain(value: Any) -> Any:
    """``value`` as JSON data: a dataclass as its fields and ``"type"``, paths absolute, non-finite numbers as
    text, a long list of numbers (a table's samples) by its length and SHA-256."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"type": type(value).__name__,
                **{f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value) if f.repr}}
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        if len(value) > MAX_LISTED_NUMBERS and all(isinstance(v, (int, float)) for v in value):
            return {"numbers": len(value), "sha256": sha256_bytes(json.dumps([repr(v) for v in value]).encode())}
        return [plain(v) for v in value]
    if isinstance(value, Path):
        return os.path.abspath(value)
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    return repr(value)


def fmu_identity(instance: str, path: Path) -> dict[str, Any]:
    """An FMU as the run used it: its path, SHA-256, and its modelDescription's GUID, model name and tool."""
    entry: dict[str, Any] = {"instance": instance, "path": os.path.abspath(path)}
    try:
        entry["sha256"] = sha256_file(path)
        with zipfile.ZipFile(path) as archive, archive.open("modelDescription.xml") as xml:
            _, root = next(ElementTree.iterparse(xml, events=("start",)))
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError, StopIteration) as exc:
        return {"sha256": None, **entry, "guid": None, "model_name": None, "generation_tool": None,
                "unreadable": f"{type(exc).__name__}: {exc}"}
    return {**entry, "guid": root.get("guid"), "model_name": root.get("modelName"),
            "generation_tool": root.get("generationTool")}


@functools.lru_cache(maxsize=1)
def software() -> dict[str, Any]:
    """Python, cosim (with its git commit when it runs from a checkout), the packages, the platform."""
    return {"python": platform.python_version(), "python_implementation": platform.python_implementation(),
            "executable": sys.executable,
            "cosim": {"version": _version("cosim"), "git": _git(Path(__file__).resolve().parents[1])},
            "packages": {name: _version(name) for name in PACKAGES},
            "platform": platform.platform(), "machine": platform.machine()}


def _version(distribution: str) -> str | None:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def _git(package: Path) -> dict[str, Any] | None:
    """The commit of the checkout that ``package`` is in, and whether tracked files differ from it.

    None when the package is not the checkout's own ``cosim`` folder (an installed copy inside some other
    repository's folder is not that repository's code), or git is missing or slow.
    """
    def git(*arguments: str) -> str | None:
        try:
            done = subprocess.run(["git", "-C", str(package), *arguments], capture_output=True, text=True,
                                  timeout=GIT_TIMEOUT_S)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout if done.returncode == 0 else None

    top = git("rev-parse", "--show-toplevel")
    if top is None or Path(top.strip()).resolve() / package.name != package:
        return None
    commit, changes = git("rev-parse", "HEAD"), git("status", "--porcelain", "--untracked-files=no")
    if commit is None or changes is None:
        return None
    return {"commit": commit.strip(), "dirty": bool(changes.strip())}
