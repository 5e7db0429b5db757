"""An earlier run of a study in its folder: the cases it completed are taken, not run again (resuming).

A sweep's folder is replaced as a whole when the study ends (``RunFolder``),
and an interrupted study commits the cases that finished (the interrupted one
partial).  A rerun into the same ``--out`` looks at each case's folder there:
if its ``run.json`` says complete and its manifest's ``case_key`` equals the
new job's (the same resolved case, FMUs by SHA-256, result-changing options
and versions), its files are hard-linked into the new run's folder (the
earlier folder is untouched until the new run commits) and the case counts
as done.  Partial cases (interrupted, diverged, crashed) run again.
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from cosim.input_limits import InputRefused, read_bounded
from cosim.runs.run_folder import RUN_MARKER
from cosim.runs.run_result import COMPLETE, RunResult
from cosim.scenario.settings import Scenario

#: the files a complete case's folder must hold to be taken (``metrics.json`` too, for the built-in system: a system
#: of the file's own has no eq. 21)
REQUIRED = ("timeseries.csv", "timeseries.parquet", RUN_MARKER)


class EarlierStudy:
    """The cases of an earlier run of a sweep in ``folder``: a committed study (a sweep's run.json at its top), or
    with ``unfinished`` the work folder of one that was killed before it committed (its cases' folders are
    there, its own run.json not yet)."""

    def __init__(self, folder: Path, unfinished: bool = False) -> None:
        self.folder = Path(folder)
        self.is_sweep = unfinished or _read(self.folder / RUN_MARKER).get("kind") == "sweep"

    def reuse(self, scenario: Scenario, key: str, out_dir: Path | None, case_key: str) -> RunResult | None:
        """The earlier case of ``scenario`` (the study's case ``key``, whose ``case_key`` is given) as its result,
        its files linked into ``out_dir``; None if it must run again."""
        if not self.is_sweep or out_dir is None:
            return None
        earlier = self.folder / out_dir.name
        run = _read(earlier / RUN_MARKER)
        manifest = run.get("manifest")
        if run.get("status") != COMPLETE or not isinstance(manifest, dict) or manifest.get("case_key") != case_key:
            return None
        required = REQUIRED if scenario.own_system is not None else (*REQUIRED, "metrics.json")
        if not all((earlier / name).is_file() for name in required):
            return None
        metrics = _read(earlier / "metrics.json")
        shutil.copytree(earlier, out_dir, copy_function=_link, dirs_exist_ok=True)
        files = sorted(p for p in out_dir.iterdir() if p.is_file())
        details = {k: run[k] for k in ("model", "coupling", "step_control") if k in run}
        return RunResult(scenario, COMPLETE, None, float(run.get("wall_time_s", 0.0)), metrics=metrics.get("eq21"),
                         details=details, rows=int(run.get("steps_recorded", 0)), files=files, key=key, reused=True)


def _link(source: str, target: str) -> None:
    """A hard link (the files are never changed in place: each is written anew and renamed), else a copy."""
    try:
        os.link(source, target)
    except OSError:
        shutil.copy2(source, target)


def _read(path: Path) -> dict:
    """A JSON object read within ``manifest_bytes``; {} for anything else (a case that cannot be taken runs
    again)."""
    try:
        data = json.loads(read_bounded(path, "manifest_bytes").decode("utf-8"))
    except (OSError, ValueError, InputRefused):
        return {}
    return data if isinstance(data, dict) else {}
