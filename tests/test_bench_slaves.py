"""`bench/slaves.py` (part of `make bench`) still measures what it says: both versions of the slaves side by side,
fed the same inputs, give every figure and the same results (the stage bit for bit, the controller's i_q to
round-off: theta^T xi is now an exactly rounded sum where 22a4049 used numpy's dot)."""
from __future__ import annotations

import json

import pytest
from conftest import load_bench


@pytest.fixture(scope="module")
def bench():
    return load_bench("slaves")


def test_the_slaves_bench_gives_every_figure_against_the_baseline(bench):
    result = bench.measure(duration=0.004, rounds=1, baseline=bench.BASELINE)
    json.dumps(result, allow_nan=False)
    assert result["steps"] == 20 and result["pairs"] == 1 and result["baseline"] == "22a4049"
    assert set(result["figures"]) == {"stage_do_step", "controller_output_and_step", "set_real_4", "get_real_4"}
    for figure in result["figures"].values():
        assert figure["baseline_us"] > 0 and figure["ours_us"] > 0 and figure["ratio_median"] > 0
    assert result["figures"]["stage_do_step"]["target_ratio"] == 0.45
    assert result["figures"]["controller_output_and_step"]["target_ratio"] == 0.5
    # the same physics: the stage's operations in the same order; the controller's theta identical (the same
    # elementwise adaptation), its i_q = theta^T xi summed exactly rather than by BLAS, so off by round-off only
    differences = result["largest_differences"]
    assert differences["stage_position"] == 0.0 and differences["controller_i_q"] < 1e-12


def test_the_slaves_bench_stages_the_two_trees_apart(bench, tmp_path):
    old = bench.stage_tree(bench.extract(bench.BASELINE, tmp_path / "old", bench.SLAVE_PATHS), tmp_path / "old_staged")
    new = bench.stage_tree(bench.REPO, tmp_path / "new_staged")
    assert old["XYStage"] is not new["XYStage"]
    assert "register_stored" in dir(new["XYStage"]) and "register_stored" not in dir(old["XYStage"])
