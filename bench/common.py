"""What the bench scripts share: pinning to one core, the machine they ran on, and paired figures.

Identical runs differ by up to 20 % on this machine, so every comparison is
made of interleaved pairs (A, B, A, B, ...) and reported as the median of the
paired differences and ratios, with their quartiles.
"""
from __future__ import annotations

import argparse
import io
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tarfile
from pathlib import Path
from typing import Sequence

import numpy as np

PIN_CORE = 1
REPO = Path(__file__).resolve().parents[1]
#: the commit the benches compare with: before the lean FMUs and the master at its floor (issue 12)
BASELINE = "22a4049"


def pin_to_core(core: int) -> None:
    """Re-execute this script under ``taskset -c core`` (every thread pinned), or pin this process if no taskset.

    Forked and spawned processes inherit the affinity: they share the core, as on a busy machine.
    """
    allowed = os.sched_getaffinity(0)
    if allowed == {core} or core not in allowed and len(allowed) == 1:
        return
    if core not in allowed:
        raise SystemExit(f"error: core {core} is not available to this process (it may use {sorted(allowed)}); "
                         f"choose one with --core")
    taskset = shutil.which("taskset")
    if taskset is None:
        os.sched_setaffinity(0, {core})
        return
    sys.stdout.flush()
    os.execv(taskset, [taskset, "-c", str(core), sys.executable, *sys.argv])


def add_pin_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--core", type=int, default=PIN_CORE, help=f"the core to pin to (default: {PIN_CORE})")
    parser.add_argument("--no-pin", action="store_true", help="do not pin to one core")


def pin_as_asked(args: argparse.Namespace) -> None:
    """Pin to ``--core`` unless ``--no-pin`` (the arguments of ``add_pin_arguments``)."""
    if not args.no_pin:
        pin_to_core(args.core)


def machine() -> dict:
    """Where the figures were measured, for the JSON."""
    return {"cpus": os.cpu_count(), "pinned_to_cores": sorted(os.sched_getaffinity(0)),
            "platform": platform.platform(), "python": platform.python_version()}


def quartiles(values: Sequence[float]) -> list[float]:
    return [float(q) for q in np.quantile(values, [0.25, 0.75])]


def paired(a: Sequence[float], b: Sequence[float]) -> dict:
    """Medians and quartiles of the paired differences ``b - a`` and ratios ``b / a`` (pair i: ``a[i]``, ``b[i]``)."""
    if len(a) != len(b) or not a:
        raise ValueError(f"paired figures need as many A as B values, at least one: {len(a)} and {len(b)}")
    differences = [y - x for x, y in zip(a, b)]
    ratios = [y / x for x, y in zip(a, b)]
    return {"difference_median": statistics.median(differences), "difference_quartiles": quartiles(differences),
            "ratio_median": statistics.median(ratios), "ratio_quartiles": quartiles(ratios)}


def extract(commit: str, folder: Path, paths: Sequence[str]) -> Path:
    """``paths`` (folders or files) of ``commit`` of this repository into ``folder``, with ``git archive``."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", commit, *paths],
                             check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    return folder
