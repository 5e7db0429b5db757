"""Issue 12 part 4: the speed-ups change no result.

``tests/golden.json`` holds what the code computed when ``u = theta^T xi`` became an exact sum, the same on every CPU
(``tests/golden_values.py`` writes it, says how, and how those values compare with e611531's):
paper_circle's positions up to its first stick within 1e-9, every eq. 21 figure of every shipped scenario (1 s
runs) within 5e-4 absolute.  ``golden_values.py check --full`` compares the full-length runs too (about 4 min).
"""
from __future__ import annotations

import json

import pytest
from golden_values import (
    ADDED_SINCE,
    EQ21_TOLERANCE,
    GOLDEN,
    POSITION_TOLERANCE,
    REPO,
    SHORT_DURATION,
    all_figures,
    positions,
)

GOLDEN_VALUES = json.loads(GOLDEN.read_text())


@pytest.mark.slow
def test_paper_circle_s_positions_up_to_the_first_stick_are_today_s(fmu_dir):
    fresh = positions(fmu_dir)
    golden = GOLDEN_VALUES["positions"]
    assert fresh["time"] == pytest.approx(golden["time"], abs=1e-12)
    assert len(golden["time"]) == 159 and golden["time"][-1] == pytest.approx(3.16)
    for name in ("stage.x.position", "stage.y.position"):
        assert fresh[name] == pytest.approx(golden[name], abs=POSITION_TOLERANCE, rel=0), name


@pytest.mark.slow
def test_every_eq21_figure_of_every_shipped_scenario_is_today_s(fmu_dir):
    fresh = all_figures(fmu_dir, SHORT_DURATION)
    golden = GOLDEN_VALUES["eq21_short"]
    assert sorted(fresh) == sorted(golden)            # every scenario file but those named as added since
    assert all((REPO / "scenarios" / name).is_file() for name in ADDED_SINCE)
    off = {(case, key): (fresh[case][key], value) for case, figures in golden.items() for key, value in figures.items()
           if not abs(fresh[case][key] - value) <= EQ21_TOLERANCE}
    assert not off
