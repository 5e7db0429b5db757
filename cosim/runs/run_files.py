"""A run's files in its folder: the same files from a co-simulation and from the monolithic model.

``timeseries.csv`` and ``timeseries.parquet`` (every recorded signal at every
communication point; the Parquet file has each column's unit in its field
metadata), ``metrics.json`` (eq. 21), ``contour.png`` and ``axes.png`` (as
Fig. 1; not with ``--no-figures``), ``run.json`` (settings, wall time, status
and the run manifest), for an error-controlled run ``steps.csv`` (every
accepted and rejected step), and for a supervised run whose FMUs said
something ``fmu.log``.  Both kinds of run write the same files with the same
columns, so they can be compared point by point.  A run that diverges, fails
or is interrupted keeps what it computed: the files are written with
``"status": "partial"`` and the reason.
"""
from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING

from cosim.atomic_files import write_csv, write_csv_chunks, write_json, write_parquet_chunks
from cosim.master.series import as_series, every_kth
from cosim.runs.in_child import in_child
from cosim.runs.run_result import RunResult
from cosim.xy import metrics, plots
from cosim.xy.names import FIGURE_COLUMNS

if TYPE_CHECKING:
    import pandas as pd

#: a figure draws at most this many points (every k-th of a longer run; the time series files hold all)
PLOT_POINTS = 50_001


def write_results(result: RunResult, out_dir: Path, figures_in_child: bool = False, figures: bool = True
                  ) -> list[Path]:
    """The run's files; the time series is read a chunk at a time, so memory does not grow with the run.

    ``figures``: draw ``contour.png`` and ``axes.png`` (where the system has the built-in figures' columns);
    without, the same other files.

    ``figures_in_child``: draw the axes figure in a forked child while this process writes the time series and
    draws the contour figure (``in_child.py``; ``cosim run``), the same files; a child that fails leaves its
    figure to this process.  The axes figure takes about what the files and the contour take together (0.38 s of
    CPU against 0.23 and 0.18 for 50,001 rows, measured with ``tight_layout``, which both figures have shed since:
    0.69x), so on two cores the writing lasts the longer of the two halves."""
    s, series = result.scenario, as_series(result.series)
    out_dir = Path(out_dir)

    def chunks():
        import pandas as pd

        return series.chunks() if series.rows else iter([pd.DataFrame(columns=list(series.columns))])

    @functools.cache
    def plotted() -> pd.DataFrame:
        """The rows the figures draw, read once in each process that draws."""
        return every_kth(series, PLOT_POINTS)

    def contour() -> Path:
        return plots.contour_plot(plotted(), out_dir / "contour.png", s.name)

    def axes() -> Path:
        return plots.axes_plot(plotted(), out_dir / "axes.png", s.name)

    drawn = figures and series.rows > 1 and set(FIGURE_COLUMNS) <= set(series.columns)
    drawing = in_child(axes) if drawn and figures_in_child else None
    pngs: list[Path] = []
    try:
        written = [write_csv_chunks(out_dir / "timeseries.csv", chunks()),
                   write_parquet_chunks(out_dir / "timeseries.parquet", chunks(), result.units)]
        if result.step_log is not None:
            written.append(write_csv(out_dir / "steps.csv", result.step_log.to_dataframe()))
        status = {"status": result.status, "reason": result.reason}
        if result.metrics is not None or result.metrics_note:
            note = {"note": result.metrics_note} if result.metrics_note else {}
            written.append(write_json(out_dir / "metrics.json", {**status, "eq21": result.metrics, **note,
                                                                  "paper": metrics.PAPER}))
        if drawn:
            pngs.append(contour())
    finally:
        done = drawing is not None and drawing()        # the child is waited for, whatever happened here
    if drawn:
        pngs.append(out_dir / "axes.png" if done else axes())
    written += pngs
    written.append(write_json(out_dir / "run.json", {
        **status, "scenario": str(s.path), "name": s.name, "duration": s.duration, "step": s.step,
        **result.details, "steps_recorded": series.rows, "wall_time_s": round(result.wall_time, 3),
        **({"manifest": result.manifest} if result.manifest else {})}))
    return written
