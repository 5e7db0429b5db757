"""Memory does not grow with a run's length, and ``output_interval`` thins what is recorded."""
from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import SCENARIOS

from cosim.runs.cosimulation import simulate
from cosim.runs.monolithic_run import simulate_monolithic
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides

#: runs `cosim` and prints the peak RSS [KiB] of its own process and of its worker
PEAK_RSS = """
import resource, sys
from cosim.cli import main
code = main(sys.argv[1:])
print("peak-rss", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
      resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr)
sys.exit(code)
"""


def integrator_scenario(tmp_path: Path, fmu: Path, duration: float, extra: str = "") -> Path:
    path = tmp_path / f"long_{duration:g}.yaml"
    path.write_text(f"name: long\nduration: {duration}\nstep: 1.0e-4\n{extra}system:\n  instances:\n"
                    f"    - {{name: faulty_x, fmu: {fmu}, parameters: {{fault: none}}}}\n"
                    f"record: [faulty_x.x, faulty_x.u, faulty_x.fault_time, faulty_x.fault_seconds]\n")
    return path


@pytest.mark.slow
def test_peak_memory_of_a_run_six_times_longer_is_within_5_mib(faulty_fmu, tmp_path):
    """40,000 and 240,000 steps at 1e-4 s, five columns: every row goes to the files, none stays in memory.
    The longer run's 200,000 more rows held in memory would be 8.0 MB (7.6 MiB) more, once as bare float64
    (twice over for a DataFrame), 2.6 MiB past the bound; measured, the peaks differ by -0.4 to +1.2 MiB."""
    peaks = {}
    for duration in (4.0, 24.0):
        done = subprocess.run([sys.executable, "-c", PEAK_RSS, "run", str(integrator_scenario(tmp_path, faulty_fmu,
                                                                                                duration)),
                               "--out", str(tmp_path / f"out_{duration:g}")], capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr
        line = next(line for line in done.stderr.splitlines() if line.startswith("peak-rss"))
        peaks[duration] = [int(v) for v in line.split()[1:]]
        assert len(pd.read_csv(tmp_path / f"out_{duration:g}" / "timeseries.csv")) == int(duration * 1e4) + 1
    for short, long in zip(peaks[4.0], peaks[24.0]):         # the supervising process, then the worker
        assert long - short < 5 * 1024, peaks


def test_output_interval_records_the_full_runs_points_on_its_grid(faulty_fmu, tmp_path):
    from cosim.scenario.scenario_loader import load_scenario as load

    (tmp_path / "thinned").mkdir()
    full = simulate(load(integrator_scenario(tmp_path, faulty_fmu, 0.5))).results
    thinned = simulate(load(integrator_scenario(tmp_path / "thinned", faulty_fmu, 0.5,
                                                "output_interval: 0.01\n"))).results
    assert len(thinned) == 51 and np.allclose(thinned["time"], np.arange(51) * 0.01, atol=1e-12, rtol=0)
    on_grid = full.iloc[::100].reset_index(drop=True)
    assert thinned.equals(on_grid)                           # the same values: only the recording is thinned


def test_the_monolithic_run_records_the_same_times_under_output_interval():
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.2)
    thinned = dataclasses.replace(scenario, output_interval=0.01)
    mono, full = simulate_monolithic(thinned).results, simulate_monolithic(scenario).results
    assert len(mono) == 21 and np.array_equal(mono["time"].to_numpy(), full["time"].to_numpy()[::50])
    assert np.array_equal(mono.to_numpy(), full.to_numpy()[::50])


def _block(tmp_path: Path, rows: int):
    """A worker's block of ``rows`` rows: the built-in system's four positions and two more columns."""
    from cosim.master.block_recorder import BlockRecorder, RecordedBlock
    from cosim.xy.names import FIGURE_COLUMNS

    path = tmp_path / f"rows_{rows}.block"
    recorder = BlockRecorder(path, rows)
    recorder.start([*FIGURE_COLUMNS, "other.a", "other.b"])
    t = np.arange(rows) * 2e-4
    values = np.column_stack([np.sin(t), np.cos(t), np.sin(t) + 1e-3, np.cos(t) - 1e-3, t, -t])
    for k in range(rows):
        recorder.observe(t[k], values[k])
    recorder.finish()
    return RecordedBlock(path)


def _peak_of_the_files(tmp_path: Path, block) -> int:
    """Peak traced memory [bytes] of the time series files and eq. 21 made from ``block``."""
    import tracemalloc

    from cosim.atomic_files import write_csv_chunks, write_parquet_chunks
    from cosim.xy.metrics import eq21

    tracemalloc.start()
    try:
        write_csv_chunks(tmp_path / f"{block.rows}.csv", block.chunks())
        write_parquet_chunks(tmp_path / f"{block.rows}.parquet", block.chunks())
        assert eq21(block)["points"]["n"] == block.rows
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.slow
def test_the_files_of_a_run_five_times_longer_take_no_more_memory(tmp_path):
    """40,000 and 200,000 rows of 7 columns: the CSV, the Parquet file and eq. 21 are made a chunk at a time, so
    their peaks differ by far less than the data.  The 160,000 more rows are 9.0 MB (8.5 MiB): holding them
    at once would be over four times the bound; traced (exact, not the noisy RSS), the peaks differ by 0.07 MB."""
    short, long = (_peak_of_the_files(tmp_path, _block(tmp_path, rows)) for rows in (40_000, 200_000))
    assert long - short < 2 * 2**20, (short, long)


def test_a_figure_of_a_long_run_draws_a_bounded_number_of_points(tmp_path, monkeypatch):
    from cosim.runs import run_files as run
    from cosim.runs.run_result import RunResult

    drawn = []
    for name in ("contour_plot", "axes_plot"):
        monkeypatch.setattr(run.plots, name, lambda frame, path, title: drawn.append(len(frame)) or path)
    block = _block(tmp_path, 120_001)
    scenario = with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=24.0)
    run.write_results(RunResult(scenario, "complete", wall_time=1.0).with_rows(block), tmp_path)
    assert drawn == [40_001, 40_001] and run.PLOT_POINTS == 50_001                # every 3rd row, the last too
