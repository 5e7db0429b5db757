"""A Monte Carlo study's summary: the quantiles, mean and standard deviation of each eq. 21 figure.

Over the complete cases only (a partial case's eq. 21 covers part of the run, or none), as ``summary.csv``
(one row per figure) and ``summary.json`` (the same, with how many cases were complete).  Quantiles are
numpy's default (linear interpolation between order statistics); ``std`` is the sample standard deviation
(divisor n - 1), null for fewer than two cases.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.atomic_files import write_csv, write_json
from cosim.studies.study_files import SUMMARY_FILES
from cosim.xy.metrics import INDEXES

QUANTILES = (0.05, 0.25, 0.50, 0.75, 0.95)
#: the eq. 21 columns of the sweep table: contour.mean, contour.std, x.mean, ...
FIGURES = tuple(f"{key}.{stat}" for key in INDEXES for stat in ("mean", "std"))


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """One row per eq. 21 figure: n, mean, std and the quantiles over the complete cases of the sweep table."""
    complete = table[table["status"] == "complete"]
    rows = []
    for figure in FIGURES:
        values = complete[figure].astype(float).to_numpy()
        row = {"figure": figure, "n": len(values),
               "mean": float(np.mean(values)) if len(values) else math.nan,
               "std": float(np.std(values, ddof=1)) if len(values) > 1 else math.nan}
        row.update({f"p{round(q * 100)}": float(np.quantile(values, q)) if len(values) else math.nan
                    for q in QUANTILES})
        rows.append(row)
    return pd.DataFrame(rows)


def format_summary(frame: pd.DataFrame) -> str:
    """``summary``'s frame as the command prints it: one line per eq. 21 figure, its mean, std and quantiles."""
    quantiles = [f"p{round(q * 100)}" for q in QUANTILES]
    lines = [f"{'':14}{'n':>5}" + "".join(f"{c:>9}" for c in ("mean", "std", *quantiles))]
    for row in frame.to_dict("records"):
        cells = "".join("        -" if math.isnan(row[c]) else f"{row[c]:9.4f}" for c in ("mean", "std", *quantiles))
        lines.append(f"{row['figure']:14}{row['n']:5d}{cells}")
    return "\n".join(lines)


def write_summary(table: pd.DataFrame, out_dir: Path) -> list[Path]:
    """``summary.csv`` and ``summary.json`` of the sweep table in ``out_dir``."""
    frame = summary(table)
    figures = {row.pop("figure"): {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}
               for row in frame.to_dict("records")}
    return [write_csv(Path(out_dir) / SUMMARY_FILES[0], frame),
            write_json(Path(out_dir) / SUMMARY_FILES[1], {
                "cases": len(table), "complete": int((table["status"] == "complete").sum()),
                "quantiles": [round(q * 100) for q in QUANTILES], "figures": figures})]
