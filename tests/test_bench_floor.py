"""`bench/floor.py` (part of `make bench`) still measures what it says: its loops compute the master's positions,
and a run with tiny settings gives every figure."""
from __future__ import annotations

import json

import pytest
from conftest import SCENARIOS, load_bench

from cosim.scenario.scenario_loader import load_scenario
from cosim.xy.xy_system import build_system

PAPER = SCENARIOS / "paper_circle.yaml"


@pytest.fixture(scope="module")
def bench():
    return load_bench("floor")


def test_the_ctypes_loop_and_the_slaves_compute_the_master_s_positions(bench, fmu_dir):
    """20 steps of the paper loop: the same arithmetic on the same inputs, so the positions agree exactly."""
    base = load_scenario(PAPER)
    with bench.loops(build_system(base, fmu_dir)) as (loop, slaves):
        figures = bench.agreement_with_master(base, 0.004, fmu_dir, loop, slaves)
        sources = bench.source_values(loop.system, base.step, 20)
        moved = loop.run(0.004, base.step, sources)
    assert figures["steps"] == 20
    for name in ("ctypes_loop", "slaves"):
        g = figures[name]
        assert g["agrees"] and g["time_offset_s"] == 0.0
        assert max(g["max_abs_x"], g["max_abs_y"], g["final_abs_x"], g["final_abs_y"]) <= 1e-9
    # the stage has moved off its start (1 rad) by then: agreement is not two loops standing still
    assert all(abs(p - 1.0) > 1e-6 for p in moved)


def test_each_source_is_evaluated_at_the_step_start(bench):
    base = load_scenario(PAPER)
    system = build_system(base)
    values = bench.source_values(system, 0.5, 2)
    source = next(s for s in system.sources if s.name == "reference.x.velocity")
    assert values["reference.x.velocity"] == [source.value(0.0), source.value(0.5), source.value(1.0)]
    assert values["disturbance.y"] == [10.0, 10.0, 10.0]


def test_the_timestamps_become_phases_that_add_up_to_the_command(bench):
    labels = [label for label, _ in bench.PHASES if label != "exit"]
    stderr = "noise\n" + "".join(f"@@ {label} {10.0 + i * 0.25!r}\n" for i, label in enumerate(labels))
    phases = bench._phases(9.5, 12.0, stderr)
    assert phases["interpreter"] == pytest.approx(0.5) and phases["imported"] == pytest.approx(0.25)
    assert phases["startup"] == pytest.approx(10.75 - 9.5)            # launch to the first step
    assert phases["exit"] == pytest.approx(12.0 - 11.25)
    assert sum(phases[label] for label, _ in bench.PHASES) == pytest.approx(12.0 - 9.5)
    with pytest.raises(SystemExit, match="left no mark first_step"):
        bench._phases(9.5, 12.0, stderr.replace("first_step", "other"))


def test_the_import_times_are_the_top_level_ones(bench):
    stderr = ("import time: self [us] | cumulative | imported package\n"
              "import time:       100 |        100 |     deep\n"
              "import time:       200 |        300 |   inner\n"
              "import time:      1000 |       1300 | numpy\n"
              "import time:        50 |         50 | cosim\n")
    assert bench.top_level_imports(stderr, 1) == {"total_s": pytest.approx(1350e-6),
                                                  "top": [{"module": "numpy", "cumulative_s": pytest.approx(1300e-6)}]}


@pytest.mark.slow
def test_the_floor_bench_measures_every_figure(bench, fmu_dir):
    settings = bench.Settings(durations=(0.004, 0.008), rounds=2, libcosim_duration=0.004, libcosim_pairs=1,
                              monolithic_duration=0.004, monolithic_runs=1, startup_pairs=1, whole_pairs=2,
                              whole_duration=0.004, profile_duration=0.004, profile_top=5, warm_up=False)
    figures = bench.measure(str(PAPER), settings, fmu_dir)
    json.dumps(figures, allow_nan=False)              # what write_json needs
    assert set(figures) == {"date", "machine", "scenario", "step_s", "coupling", "settings", "agreement",
                            "per_step", "libcosim", "monolithic", "one_step_run", "imports", "whole_run", "profile",
                            "targets"}
    step = figures["per_step"]
    assert step["steps"] == [20, 40] and step["rounds"] == 2
    assert step["master_stepping"] == ["compiled"]            # the figures are the compiled loop's
    for kind in ("master", "master_execution", "fmi_calls", "ctypes_loop", "slaves"):
        walls = step["wall_s"][kind]
        per_step = [(b - a) / 20 for a, b in zip(walls["0.004"], walls["0.008"])]
        assert step["per_step_s"][kind] == pytest.approx(per_step)
        assert step[f"{kind}_us"] == pytest.approx(sum(per_step) / 2 * 1e6)          # the median of two
    differences = [m - c for m, c in zip(step["per_step_s"]["master"], step["per_step_s"]["ctypes_loop"])]
    assert step["master_above_loop_us"] == pytest.approx(sum(differences) / 2 * 1e6)
    lib = figures["libcosim"]
    assert lib["instances"] == ["trajectory", "stage", "controller_x", "controller_y"] and lib["steps"] == 20
    assert lib["ours_over_libcosim"] == pytest.approx(lib["ours_s"][0] / lib["libcosim_s"][0])
    assert lib["agreement"]["max_abs_x"] < 1e-12 and lib["agreement"]["max_abs_y"] < 1e-12
    one = figures["one_step_run"]
    assert one["command"].startswith("cosim run ") and "--duration 0.0002" in one["command"]
    assert sum(one["phases_median_s"][label] for label, _ in bench.PHASES) == pytest.approx(
        one["timestamped_wall_s"][0])
    assert 0 < one["phases_median_s"]["startup"] < one["timestamped_wall_s"][0]
    assert figures["imports"]["total_s"] > 0 and len(figures["imports"]["top"]) == 8
    assert len(figures["profile"]["top"]) == 5 and figures["monolithic"]["wall_median_s"] > 0
    whole = figures["whole_run"]
    assert "--duration 0.004" in whole["command"] and len(whole["wall_s"]) == len(whole["timestamped_wall_s"]) == 2
    baseline = whole["baseline"]
    assert baseline["commit"] == "22a4049" and len(baseline["wall_s"]) == 2
    ratios = sorted(ours / theirs for ours, theirs in zip(whole["wall_s"], baseline["wall_s"]))
    assert baseline["ours_over_baseline"] == pytest.approx(sum(ratios) / 2)        # the median of two paired ratios
    assert whole["per_step_us"] == pytest.approx((whole["wall_median_s"] - one["wall_median_s"]) / 19 * 1e6)
    targets = figures["targets"]
    assert {key: t["target"] for key, t in targets.items()} == {
        "master_above_loop_us": 15.0, "ours_over_libcosim": 0.5, "cosim_run_over_baseline": 0.4, "startup_s": 0.7,
        "writing_and_plots_s": 0.5}
    assert targets["cosim_run_over_baseline"]["measured"] == baseline["ours_over_baseline"]
    assert targets["writing_and_plots_s"]["measured"] == whole["phases_median_s"]["written"]
    assert targets["startup_s"]["measured"] == one["phases_median_s"]["startup"]
    for t in targets.values():
        assert t["met"] is None or t["met"] == (t["measured"] <= t["target"])


def test_the_floor_bench_explains_itself(bench, capsys):
    with pytest.raises(SystemExit) as exit_:
        bench.main(["--help"])
    assert exit_.value.code == 0
    help_text = capsys.readouterr().out
    assert "at most 5 us per instance per macro step" in " ".join(help_text.split())
    assert "--rounds" in help_text and "--libcosim-pairs" in help_text and "--baseline" in help_text
    assert "at most 0.4x the baseline's" in " ".join(help_text.split())

