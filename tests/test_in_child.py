"""runs/in_child.py and ``write_results(figures_in_child=True)``: the figures drawn in a forked child."""
from __future__ import annotations

import os

from conftest import SCENARIOS

from cosim.runs.in_child import in_child
from cosim.runs.monolithic_run import simulate_monolithic
from cosim.runs.run_files import write_results
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides


def test_the_child_does_the_work_and_says_whether_it_completed(tmp_path):
    parent = os.getpid()
    assert in_child(lambda: (tmp_path / "done").write_text(str(os.getpid())))() is True
    assert int((tmp_path / "done").read_text()) != parent
    assert in_child(lambda: 1 / 0)() is False
    assert os.getpid() == parent                    # the failing child left with os._exit, not through here


def test_figures_drawn_in_a_child_are_the_files_drawn_here(tmp_path):
    result = simulate_monolithic(with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.05))
    here = write_results(result, tmp_path / "here")
    child = write_results(result, tmp_path / "child", figures_in_child=True)
    assert [p.name for p in child] == [p.name for p in here]
    names = ["timeseries.csv", "timeseries.parquet", "metrics.json", "contour.png", "axes.png"]
    assert set(names) <= {p.name for p in here}
    for name in names:
        assert (tmp_path / "child" / name).read_bytes() == (tmp_path / "here" / name).read_bytes(), name


def test_a_failing_child_leaves_the_figures_to_this_process(tmp_path, monkeypatch):
    import cosim.runs.run_files as run

    monkeypatch.setattr(run, "in_child", lambda work: lambda: False)     # as a child that died
    result = simulate_monolithic(with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.05))
    written = write_results(result, tmp_path, figures_in_child=True)
    assert (tmp_path / "contour.png").stat().st_size > 1000 and (tmp_path / "axes.png") in written


def test_the_child_draws_the_axes_figure_while_this_process_writes_the_files_and_the_contour(tmp_path, monkeypatch):
    """The longer figure (axes) beside the files and the shorter one (contour): on two cores, the longer half."""
    import cosim.runs.run_files as run

    children = []
    monkeypatch.setattr(run, "in_child", lambda work: children.append(work) or (lambda: True))   # not run yet
    result = simulate_monolithic(with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.05))
    written = write_results(result, tmp_path, figures_in_child=True)
    assert (tmp_path / "contour.png").is_file() and not (tmp_path / "axes.png").exists()
    assert [p.name for p in written][-3:] == ["contour.png", "axes.png", "run.json"]
    (work,) = children
    work()                                           # what the child would have drawn
    assert (tmp_path / "axes.png").stat().st_size > 1000
