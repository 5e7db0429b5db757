"""The paper's performance indexes (eq. 21) and its reported values.

Per axis the tracking error is ``E(k) = |e_i(k)|``; for the contour
``E(k) = sqrt(e_x(k)^2 + e_y(k)^2)``.  ``m`` is the mean of ``E`` over the n
recorded points and ``E_s`` its standard deviation with divisor ``n`` (eq. 21.2).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from cosim.scenario.xy_setup import AXES
from cosim.xy.names import position, reference

#: Section 4 of the paper: (mean, standard deviation).
PAPER = {"x": (0.0488, 0.0647), "y": (0.0530, 0.1347), "contour": (0.079, 0.119)}
INDEXES = tuple(PAPER)


def tracking_errors(results: pd.DataFrame) -> pd.DataFrame:
    """e = reference - position per axis, from the recorded columns."""
    return pd.DataFrame({"time": results["time"],
                         **{axis: results[reference(axis)] - results[position(axis)] for axis in AXES}})


def _index(errors: np.ndarray) -> dict[str, float]:
    return {"mean": float(np.mean(errors)), "std": float(np.sqrt(np.mean((errors - np.mean(errors)) ** 2)))}


def eq21(results: pd.DataFrame, start: float = 0.0) -> dict[str, dict[str, float]]:
    """Mean and standard deviation of the tracking error per axis and of the contour error."""
    errors = tracking_errors(results)
    errors = errors[errors["time"] >= start]
    if errors.empty:
        raise ValueError(f"no recorded points at or after t = {start}")
    ex, ey = errors["x"].to_numpy(), errors["y"].to_numpy()
    return {"x": _index(np.abs(ex)), "y": _index(np.abs(ey)), "contour": _index(np.hypot(ex, ey)),
            "points": {"n": int(len(ex)), "start": float(errors["time"].iloc[0]),
                       "end": float(errors["time"].iloc[-1])}}


def eq21_or_none(results: pd.DataFrame, start: float = 0.0, end: float = math.inf) -> dict | None:
    """eq. 21 over ``[start, end]``, or None without points there or without the columns (a custom system's)."""
    try:
        return eq21(results[results["time"] <= end], start)
    except (ValueError, KeyError):
        return None


def no_eq21_reason(results: pd.DataFrame, start: float) -> str | None:
    """Why the built-in system's run has no eq. 21: no recorded point at or after ``start``; None when it has
    points there, or when it is not the built-in system (no reference and position columns)."""
    if results.empty or not {reference(a) for a in AXES} | {position(a) for a in AXES} <= set(results.columns):
        return None
    end = float(results["time"].iloc[-1])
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
