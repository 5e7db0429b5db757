"""The figures like the paper's Fig. 1: the X-Y contour, and each axis against its reference."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from cosim.atomic_files import write_atomically
from cosim.xy.metrics import tracking_errors
from cosim.xy.names import position, reference

if TYPE_CHECKING:
    import pandas as pd


#: fixed margins (fractions of the figure), wide enough for the tick labels of these axes (``tests/test_plots.py``:
#: errors from 1e-4 to 3, positions up to 30): ``tight_layout`` measured every text first, a third of each figure's time
CONTOUR_MARGINS = {"left": 0.15, "right": 0.96, "bottom": 0.1, "top": 0.93}
AXES_MARGINS = {"left": 0.14, "right": 0.97, "bottom": 0.07, "top": 0.95, "hspace": 0.1}


#: zlib's fastest level for the PNG files (Pillow's default is 6): the axes figure in 0.82x the time, the contour in
#: 0.86x, for files about a third larger (220 to 290 kB for a 10 s run's axes), the same pixels
PNG_COMPRESSION = 1


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path: Path, dpi: int) -> Path:
    """Write ``fig`` to ``path`` atomically (``write_atomically``) as a PNG, and close it, written or not."""
    try:
        write_atomically(path, lambda p: fig.savefig(p, dpi=dpi, format="png",
                                                     pil_kwargs={"compress_level": PNG_COMPRESSION}))
    finally:
        pyplot().close(fig)
    return path


def contour_plot(results: pd.DataFrame, path: Path, title: str) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.plot(results[reference("x")], results[reference("y")], "k--", lw=1, label="reference")
    ax.plot(results[position("x")], results[position("y")], "C0", lw=1.2, label="stage")
    ax.set_xlabel("X position [rad]")
    ax.set_ylabel("Y position [rad]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{title}: contour tracking (Fig. 1(a))")
    ax.legend(loc="upper right")
    ax.grid(True, alpha=0.3)
    fig.subplots_adjust(**CONTOUR_MARGINS)
    return save_png(fig, path, dpi=120)


def axes_plot(results: pd.DataFrame, path: Path, title: str) -> Path:
    plt = pyplot()
    errors = tracking_errors(results)
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    t = results["time"]
    for ax, axis in zip(axes[:2], ("x", "y")):
        ax.plot(t, results[reference(axis)], "k--", lw=1, label="reference")
        ax.plot(t, results[position(axis)], "C0", lw=1.2, label="position")
        ax.set_ylabel(f"{axis.upper()} [rad]")
        ax.legend(loc="upper right")
        ax.grid(True, alpha=0.3)
    axes[2].plot(t, errors["x"], "C1", lw=1, label="e_x")
    axes[2].plot(t, errors["y"], "C2", lw=1, label="e_y")
    axes[2].set_ylabel("tracking error [rad]")
    axes[2].set_xlabel("time [s]")
    axes[2].legend(loc="upper right")
    axes[2].grid(True, alpha=0.3)
    axes[0].set_title(f"{title}: X and Y axes (Fig. 1(b))")
    fig.subplots_adjust(**AXES_MARGINS)
    return save_png(fig, path, dpi=120)
