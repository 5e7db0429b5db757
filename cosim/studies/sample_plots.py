"""A Monte Carlo study's figures: the distribution of the contour error, and its scatter against each varied key.

The contour error is eq. 21's mean contour error ``contour.mean`` of each complete case (``sweep.csv``).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import pandas as pd

from cosim.studies.study_files import PLOT_FILES
from cosim.xy.plots import pyplot, save_png

FIGURE = "contour.mean"
LABEL = "contour error, eq. 21 mean [rad]"


def write_sample_plots(table: pd.DataFrame, varied: Sequence[str], out_dir: Path) -> list[Path]:
    """``contour_error_histogram.png`` and ``contour_error_scatter.png`` of the complete cases (none without any)."""
    complete = table[table["status"] == "complete"]
    if complete.empty:
        return []
    return [_histogram(complete, Path(out_dir) / PLOT_FILES[0]),
            _scatter(complete, varied, Path(out_dir) / PLOT_FILES[1])]


def _histogram(complete: pd.DataFrame, path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    values = complete[FIGURE].astype(float)
    ax.hist(values, bins=max(5, min(40, int(math.sqrt(len(values))) * 2)), color="C0", edgecolor="white")
    ax.axvline(values.median(), color="k", ls="--", lw=1, label=f"median {values.median():.4g}")
    ax.set_xlabel(LABEL)
    ax.set_ylabel("cases")
    ax.set_title(f"distribution over {len(values)} complete cases")
    ax.legend(loc="upper right")
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def _scatter(complete: pd.DataFrame, varied: Sequence[str], path: Path) -> Path:
    plt = pyplot()
    columns = min(3, len(varied))
    rows = math.ceil(len(varied) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.4 * rows), squeeze=False, sharey=True)
    for ax, key in zip(axes.flat, varied):
        ax.scatter(complete[key].astype(float), complete[FIGURE].astype(float), s=10, alpha=0.7)
        ax.set_xlabel(key)
        ax.grid(True, alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel(LABEL)
    for ax in list(axes.flat)[len(varied):]:
        ax.set_visible(False)
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    return save_png(fig, path, dpi=110)
