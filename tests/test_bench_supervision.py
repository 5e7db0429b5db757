"""`bench/supervision.py` (part of `make bench`) still runs: its measurement with tiny settings gives every figure."""
from __future__ import annotations

import json

import pytest
from conftest import SCENARIOS, load_bench


def bench_module():
    return load_bench("supervision")


def test_the_supervision_bench_measures_every_figure(fmu_dir):
    bench = bench_module()
    figures = bench.measure(str(SCENARIOS / "paper_circle.yaml"), durations=(0.004, 0.008), pairs=(1, 1),
                            fmu_dir=fmu_dir, micro_rows=300, micro_calls=1000, micro_repeats=3,
                            poll_seconds=0.1, warm_up=False)
    json.dumps(figures, allow_nan=False)              # what write_json needs
    assert [(r["duration_s"], r["steps"], r["pairs"]) for r in figures["runs"]] == [(0.004, 20, 1), (0.008, 40, 1)]
    for run in figures["runs"]:
        assert run["supervisor_cpu_median_s"] >= 0
        for kind in ("wall", "cpu"):
            k = run[kind]
            assert len(k["in_process_s"]) == len(k["supervised_s"]) == 1
            assert k["difference_median_s"] == pytest.approx(k["supervised_s"][0] - k["in_process_s"][0])
            assert k["ratio_median"] == pytest.approx(k["supervised_s"][0] / k["in_process_s"][0])
    # two points: the line goes through both medians
    first, second = (r["wall"]["difference_median_s"] for r in figures["runs"])
    line = figures["wall_fit"]
    assert line["per_step_s"] == pytest.approx((second - first) / 20)
    assert line["per_run_s"] == pytest.approx(first - 20 * line["per_step_s"])
    assert set(figures["cpu_fit"]) == set(line)
    micro = figures["micro"]
    assert micro["columns"] == 12 and micro["rows"] == 300     # paper_circle records 12 signals besides time
    # the calls of 20 more steps (those of set-up cancel): at least a do_step of each of the 3 instances
    short, long = figures["runs"]
    assert micro["fmi_calls_per_step"] == (long["fmi_calls"] - short["fmi_calls"]) / 20 >= 3
    for key in ("block_recorder_observe_s", "recording_observer_observe_s", "block_read_back_per_row_s",
                "recording_observer_to_dataframe_per_row_s", "heartbeat_shared_write_s", "heartbeat_plain_write_s",
                "call_statistics_add_with_perf_counter_s", "fork_and_wait_s", "instrumentation_per_step_s"):
        assert 0 < micro[key] < 0.1, key
    for key in ("observe_difference_s", "read_back_difference_per_row_s", "heartbeat_difference_s"):
        assert abs(micro[key]) < 1e-4, key             # medians of paired differences: any sign, but small
    assert micro["supervised_per_step_explained_s"] == pytest.approx(
        micro["observe_difference_s"] + micro["read_back_difference_per_row_s"] + micro["polling_per_step_s"]
        + micro["fmi_calls_per_step"] * micro["heartbeat_difference_s"])
    targets = figures["targets"]
    assert (targets["per_run"]["target_s"], targets["per_step"]["target_s"]) == (0.15, 1e-6)
    for key in ("per_run", "per_step"):
        target = targets[key]
        assert target["met"] == target["wall"]["met"]
        for kind in ("wall", "cpu"):
            verdict, fitted = target[kind], figures[f"{kind}_fit"]
            assert verdict["measured_s"] == fitted[f"{key}_s"]
            assert verdict["met"] == (verdict["measured_s"] <= target["target_s"])
            low, high = verdict["interval90_s"]
            assert low <= high and verdict["conclusive"] == (high <= target["target_s"] if verdict["met"]
                                                             else low > target["target_s"])
    assert targets["per_step"]["micro"] == {"measured_s": micro["supervised_per_step_explained_s"],
                                            "met": micro["supervised_per_step_explained_s"] <= 1e-6}
    assert figures["machine"]["cpus"] >= 1 and figures["step_s"] == 2e-4


def test_the_supervision_bench_explains_itself(capsys):
    with pytest.raises(SystemExit) as exit_:
        bench_module().main(["--help"])
    assert exit_.value.code == 0
    help_text = capsys.readouterr().out
    assert "0.15 s per run and 1 us per macro step" in help_text and "--pairs" in help_text
