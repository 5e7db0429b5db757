"""The paper's performance indexes (eq. 21) and its reported values.

Per axis the tracking error is ``E(k) = |e_i(k)|``; for the contour
``E(k) = sqrt(e_x(k)^2 + e_y(k)^2)``.  ``m`` is the mean of ``E`` over the n
recorded points and ``E_s`` its standard deviation with divisor ``n`` (eq. 21.2).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from cosim.master.series import TimeSeries, as_series
from cosim.scenario.xy_setup import AXES
from cosim.xy.names import position, reference

if TYPE_CHECKING:                  # eq. 21 reads the frames a series gives; it makes one only in tracking_errors
    import pandas as pd

#: Section 4 of the paper: (mean, standard deviation).
PAPER = {"x": (0.0488, 0.0647), "y": (0.0530, 0.1347), "contour": (0.079, 0.119)}
INDEXES = tuple(PAPER)


def tracking_errors(results: pd.DataFrame) -> pd.DataFrame:
    """e = reference - position per axis, from the recorded columns."""
    import pandas as pd

    return pd.DataFrame({"time": results["time"],
                         **{axis: results[reference(axis)] - results[position(axis)] for axis in AXES}})


class _Moments:
    """Count, mean and sum of squared deviations of a stream of chunks, merged as Chan et al. do.

    Each chunk's own moments come from numpy (two passes over the chunk), so a run of one chunk gives
    exactly numpy's mean and standard deviation; the merge keeps the deviations accurate for any length.
    """

    def __init__(self) -> None:
        self.n, self.mean, self.m2 = 0, 0.0, 0.0

    def add(self, values: np.ndarray) -> None:
        n, mean = len(values), float(np.mean(values))
        m2 = float(np.sum((values - mean) ** 2))
        total = self.n + n
        delta = mean - self.mean
        self.mean += delta * n / total
        self.m2 += m2 + delta * delta * self.n * n / total
        self.n = total

    def index(self) -> dict[str, float]:
        return {"mean": self.mean, "std": math.sqrt(self.m2 / self.n)}


def eq21(results: pd.DataFrame | TimeSeries, start: float = 0.0, end: float = math.inf) -> dict[str, dict[str, float]]:
    """Mean and standard deviation (divisor n) of the tracking error per axis and of the contour error.

    Read a chunk at a time: a run of any length takes the memory of one chunk.
    """
    moments = {key: _Moments() for key in INDEXES}
    first = last = None
    for chunk in as_series(results).chunks():
        errors = tracking_errors(chunk)
        errors = errors[(errors["time"] >= start) & (errors["time"] <= end)]
        if errors.empty:
            continue
        ex, ey = errors["x"].to_numpy(), errors["y"].to_numpy()
        moments["x"].add(np.abs(ex))
        moments["y"].add(np.abs(ey))
        moments["contour"].add(np.hypot(ex, ey))
        first = float(errors["time"].iloc[0]) if first is None else first
        last = float(errors["time"].iloc[-1])
    if first is None:
        raise ValueError(f"no recorded points at or after t = {start}")
    return {**{key: m.index() for key, m in moments.items()},
            "points": {"n": moments["x"].n, "start": first, "end": last}}


def eq21_or_none(results: pd.DataFrame | TimeSeries, start: float = 0.0, end: float = math.inf) -> dict | None:
    """eq. 21 over ``[start, end]``, or None without points there or without the columns (a custom system's)."""
    try:
        return eq21(results, start, end)
    except (ValueError, KeyError):
        return None


def no_eq21_reason(results: pd.DataFrame | TimeSeries, start: float) -> str | None:
    """Why the built-in system's run has no eq. 21: no recorded point at or after ``start``; None when it has
    points there, or when it is not the built-in system (no reference and position columns)."""
    series = as_series(results)
    if not series.rows or not {reference(a) for a in AXES} | {position(a) for a in AXES} <= set(series.columns):
        return None
    end = start
    for chunk in series.chunks():
        end = float(chunk["time"].iloc[-1])
    if end >= start:
        return None
    return f"no recorded points at or after metrics.start = {start:g} s (the run ends at {end:g} s)"


def summary_table(metrics: dict[str, dict[str, float]]) -> str:
    """The eq. 21 metrics beside the paper's, as fixed-width text."""
    lines = [f"{'':10} {'mean':>9} {'paper':>9} {'std':>9} {'paper':>9}"]
    for key, label in (("x", "X axis"), ("y", "Y axis"), ("contour", "contour")):
        m, s = metrics[key]["mean"], metrics[key]["std"]
        pm, ps = PAPER[key]
        lines.append(f"{label:10} {m:9.4f} {pm:9.4f} {s:9.4f} {ps:9.4f}")
    return "\n".join(lines)


def side_by_side(rows: list[tuple[str, dict[str, dict[str, float]] | None]]) -> str:
    """eq. 21 of several runs, one line each (mean / std per axis and contour), under the paper's line."""
    width = max(len("the paper (reported)"), *(len(name) for name, _ in rows))
    lines = [f"{'':{width}}  {'X axis':>17}  {'Y axis':>17}  {'contour':>17}"]
    paper = {k: {"mean": v[0], "std": v[1]} for k, v in PAPER.items()}
    for name, m in [("the paper (reported)", paper), *rows]:
        cells = ["-" if m is None else f"{m[k]['mean']:.4f} / {m[k]['std']:.4f}" for k in ("x", "y", "contour")]
        lines.append(f"{name:{width}}  " + "  ".join(f"{c:>17}" for c in cells))
    return "\n".join(lines)
