"""The metrics table of a sweep: one row per case, its swept or drawn values, eq. 21, status and wall time.

As ``sweep.csv`` and ``sweep.parquet``; a Monte Carlo study adds its summary and figures
(``sample_summary.py``, ``sample_plots.py``).

Every case is checked before the first one runs (``check_cases``), so a bad value in
the last case does not leave the others' folders behind without a table.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import pandas as pd

from cosim.atomic_files import write_csv, write_parquet_chunks
from cosim.runs.run_folder import RUN_MARKER
from cosim.runs.run_result import RunResult
from cosim.scenario.run_names import case_folder
from cosim.studies.study_files import TABLE_FILES
from cosim.xy.metrics import INDEXES


def sweep_table(results: Sequence[RunResult]) -> pd.DataFrame:
    rows = []
    for r in results:
        sample = {} if r.scenario.sample is None else {"sample": r.scenario.sample}
        row = {"case": r.scenario.name, **sample, **r.scenario.case_values, "status": r.status, "reason": r.reason,
               "wall_time_s": round(r.wall_time, 3)}
        for key in INDEXES:
            for stat in ("mean", "std"):
                row[f"{key}.{stat}"] = r.metrics[key][stat] if r.metrics else None
        rows.append(row)
    return pd.DataFrame(rows)


def check_cases(cases, fmu_dir: Path | None, monolithic: bool) -> None:
    """Build every case's system and check its values against the FMUs (or the monolithic model)."""
    from cosim.errors import CosimError, ScenarioError
    from cosim.master.parameters import check_parameters
    from cosim.xy import monolithic as model
    from cosim.xy.xy_system import build_system

    for case in cases:
        try:
            system = build_system(case, fmu_dir)
            if monolithic:
                model.ClosedLoopModel.from_system(system)
            else:
                check_parameters(system)
        except ScenarioError as exc:
            raise ScenarioError(f"{case.path} ({case.name})", exc.key, exc.message) from None
        except CosimError as exc:
            raise type(exc)(f"{case.path} ({case.name}): {exc}") from None


def write_sweep_results(results: Sequence[RunResult], out_dir: Path, figures: bool = True) -> list[Path]:
    """The table as ``sweep.csv`` and ``sweep.parquet``; for a Monte Carlo study also its summary and (with
    ``figures``) its figures."""
    table = sweep_table(results)
    written = [write_csv(Path(out_dir) / TABLE_FILES[0], table),
               write_parquet_chunks(Path(out_dir) / TABLE_FILES[1], [_one_type_per_column(table)])]
    if any(r.scenario.sample is not None for r in results):
        from cosim.studies.sample_plots import write_sample_plots
        from cosim.studies.sample_summary import write_summary

        written += write_summary(table, out_dir)
        if figures:
            written += write_sample_plots(table, list(results[0].scenario.case_values), out_dir)
    return written


def _one_type_per_column(table: pd.DataFrame) -> pd.DataFrame:
    """A column of a grid that mixes kinds of values (``[1, fast]``) as text: Parquet holds one type a column."""
    mixed = [c for c in table.columns if table[c].dtype == object
             and len({type(v) for v in table[c] if v is not None}) > 1]
    return table.assign(**{c: table[c].map(lambda v: None if v is None else str(v)) for c in mixed})


def write_study_record(results: Sequence[RunResult], scenario_file: str | Path, out_dir: Path,
                       not_run: Sequence[str] = (), stopped_by: str | None = None) -> Path:
    """The study's own run.json: its cases and how each ended (the folder is one run, replaced as a whole).

    ``not_run``: the cases that a stop (``stopped_by``: its reason) kept from starting; they make the study partial
    too, though none of them is in the table."""
    from cosim.atomic_files import write_json

    partial = [r for r in results if r.status != "complete"]
    total = len(results) + len(not_run)
    reasons = [f"{len(partial)} of {total} cases partial"] if partial else []
    if not_run:
        reasons.append(f"{len(not_run)} of {total} cases not run ({stopped_by or 'stopped'})")
    return write_json(Path(out_dir) / RUN_MARKER, {
        "status": "partial" if reasons else "complete",
        "reason": "; ".join(reasons) or None,
        "kind": "sweep", "scenario": str(scenario_file),
        "cases": [{"name": r.scenario.name, "folder": case_folder(r.scenario.name), "status": r.status,
                   "reason": r.reason} for r in results],
        **({"not_run": list(not_run)} if not_run else {})})
