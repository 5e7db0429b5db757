"""`bench/python_steps.py` (part of `make bench`) still measures what it says: each tree's own Python path, per step."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import REPO, load_bench


@pytest.mark.slow
def test_each_tree_is_measured_on_its_own_python_path_per_step(fmu_dir, tmp_path):
    bench = load_bench("python_steps")
    ours = bench.per_step(REPO, "paper_circle.yaml", 0.5, fmu_dir)
    assert ours["steps"] == [250, 2500] and ours["per_step_s"] > 0       # 0.05 s and 0.5 s at 2e-4 s a step
    done = subprocess.run([sys.executable, str(REPO / "bench" / "python_steps.py"), "--pairs", "1", "--duration",
                           "0.5", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path), "--no-pin"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    figures = json.loads((tmp_path / "python_steps.json").read_text())
    assert figures["baseline"] == "fc5366e" and set(figures["scenarios"]) == set(bench.SCENARIOS)
    for scenario in figures["scenarios"].values():
        assert len(scenario["ours_per_step_s"]) == len(scenario["baseline_per_step_s"]) == 1
        assert scenario["ratio_median"] == pytest.approx(scenario["ours_per_step_s"][0]
                                                         / scenario["baseline_per_step_s"][0])
    assert "x the baseline's time per step" in done.stdout
