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

import argparse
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
from typing import Any
from xml.etree import ElementTree

from cosim.scenario.settings import Scenario
from cosim.xy.xy_system import build_system

#: the distributions whose versions a manifest records
PACKAGES = ("fmpy", "pythonfmu", "numpy", "scipy", "pandas")
#: the ``cosim run`` options that change the scenario file's settings (``cli._overridden``), and ``--fmu-dir``
OVERRIDES = ("duration", "step", "coupling", "sgn_epsilon", "fmu_dir")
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


def run_options(args: argparse.Namespace) -> dict[str, Any]:
    """The options of a ``cosim run`` command (defaults included) that a rerun sets again.

    Paths are made absolute, so a rerun from another folder finds the same FMUs.
    """
    skip = {"func", "command", "verbose", "scenario", "out", "workers", "dask", "quiet", "no_resume"}  # no result changes
    options = {k: v for k, v in vars(args).items()
               if k not in skip and (v is None or isinstance(v, (str, int, float, bool)))}
    if options.get("fmu_dir"):
        options["fmu_dir"] = os.path.abspath(options["fmu_dir"])
    return options


def fmu_identities(scenario: Scenario, args: argparse.Namespace) -> list[dict[str, Any]]:
    """Each FMU that a ``cosim run`` of ``scenario`` with ``args`` loads, identified before it runs (a file
    replaced while the run goes on does not change what the manifest says the run used)."""
    options = run_options(args)
    if options.get("monolithic"):
        return []
    fmu_dir = Path(options["fmu_dir"]) if options.get("fmu_dir") else None
    return [fmu_identity(i.name, i.fmu) for i in build_system(scenario, fmu_dir).instances]


def run_manifest(scenario: Scenario, args: argparse.Namespace, fmus: list[dict[str, Any]], started: str,
                 status: str) -> dict[str, Any]:
    """The manifest of a ``cosim run`` of ``scenario`` (one case of it) with the options ``args`` and the FMUs
    ``fmus`` (``fmu_identities``), ending now."""
    return build_manifest(scenario, fmus, run_options(args), started, utc_now(), status)


def build_manifest(scenario: Scenario, fmus: list[dict[str, Any]], options: dict[str, Any], started: str,
                   ended: str, status: str) -> dict[str, Any]:
    """The manifest of a run of ``scenario`` with the FMUs ``fmus`` (``fmu_identity`` each; none for a monolithic
    run) and the ``cosim run`` ``options`` (``run_options``), between ``started`` and ``ended`` (``utc_now``)."""
    text = scenario.source
    return {
        "kind": "monolithic" if options.get("monolithic") else "co-simulation",
        "solver": ({k: options.get(k) for k in ("method", "rtol", "atol")} if options.get("monolithic") else None),
        "scenario": {"file": os.path.abspath(scenario.path), "case": scenario.name if scenario.case_values else None,
                     "sha256": sha256_bytes(text.encode("utf-8")) if text is not None else None,
                     "text": text, "resolved": resolved(scenario)},
        "overrides": {k: options[k] for k in OVERRIDES if options.get(k) is not None},
        "options": options,
        "fmus": fmus,
        "software": software(),
        "started": started, "ended": ended, "status": status,
    }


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
