"""The files a study writes into its folder beside its cases' folders, named once: the writers use these names,
and no case of a study may be named as one of them (its folder would take the file's place)."""
from __future__ import annotations

from cosim.runs.run_folder import RUN_MARKER

#: ``sweep_table.write_sweep_results``
TABLE_FILES = ("sweep.csv", "sweep.parquet")
#: ``sample_summary.write_summary``
SUMMARY_FILES = ("summary.csv", "summary.json")
#: ``sample_plots.write_sample_plots``
PLOT_FILES = ("contour_error_histogram.png", "contour_error_scatter.png")
#: every one of them, the study's ``run.json`` too
STUDY_FILES = (RUN_MARKER, *TABLE_FILES, *SUMMARY_FILES, *PLOT_FILES)
