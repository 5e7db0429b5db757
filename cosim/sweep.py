"""The metrics table of a sweep: one row per case, its swept values, eq. 21, status and wall time."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import pandas as pd

from .metrics import INDEXES
from .results import write_csv
from .run import RunResult


def sweep_table(results: Sequence[RunResult]) -> pd.DataFrame:
    rows = []
    for r in results:
        row = {"case": r.scenario.name, "status": r.status, "reason": r.reason, "wall_time_s": round(r.wall_time, 3)}
        for key in INDEXES:
            for stat in ("mean", "std"):
                row[f"{key}.{stat}"] = r.metrics[key][stat] if r.metrics else None
        rows.append(row)
    return pd.DataFrame(rows)


def write_sweep_table(results: Sequence[RunResult], out_dir: Path) -> Path:
    return write_csv(Path(out_dir) / "sweep.csv", sweep_table(results))
