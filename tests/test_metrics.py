"""xy/metrics.py: eq. 21 against values computed by hand, and the README's Results table against real runs."""
from __future__ import annotations

import re

import pandas as pd
import pytest
from conftest import REPO, SCENARIOS

from cosim.xy.metrics import eq21, no_eq21_reason


def frame(ex, ey):
    """Recorded columns with the given tracking errors (reference - position), positions at 0."""
    n = len(ex)
    return pd.DataFrame({"time": [0.1 * k for k in range(n)],
                         "reference.x.position": ex, "stage.x.position": [0.0] * n,
                         "reference.y.position": ey, "stage.y.position": [0.0] * n})


def test_eq21_by_hand_with_the_population_divisor():
    """e_x = (3, 0), e_y = (4, 0): E = (5, 0), so m = 2.5 and E_s = sqrt(((5-2.5)^2 + (0-2.5)^2) / 2) = 2.5
    (the divisor is n, eq. 21.2; n - 1 would give 3.54).  Per axis E = |e_i|."""
    m = eq21(frame([3.0, 0.0], [4.0, 0.0]))
    assert m["contour"] == {"mean": 2.5, "std": 2.5}
    assert m["x"] == {"mean": 1.5, "std": 1.5} and m["y"] == {"mean": 2.0, "std": 2.0}
    assert m["points"] == {"n": 2, "start": 0.0, "end": 0.1}


def test_eq21_takes_absolute_errors_and_only_the_points_from_start():
    m = eq21(frame([-3.0, 1.0, -1.0, 2.0], [0.0, -1.0, 1.0, 0.0]), start=0.1)
    assert m["points"]["n"] == 3
    assert m["x"]["mean"] == pytest.approx(4 / 3) and m["x"]["std"] == pytest.approx((2 / 9) ** 0.5)
    assert m["contour"]["mean"] == pytest.approx((2 * 2 ** 0.5 + 2) / 3)


def test_no_eq21_says_why_only_when_metrics_start_is_past_the_last_point():
    points = frame([1.0, 2.0, 3.0], [0.0, 0.0, 0.0])                   # t = 0, 0.1, 0.2
    assert no_eq21_reason(points, 0.2) is None
    assert no_eq21_reason(points, 0.5) == ("no recorded points at or after metrics.start = 0.5 s (the run ends "
                                           "at 0.2 s)")
    assert no_eq21_reason(points.drop(columns="stage.y.position"), 0.5) is None     # not the built-in system


def test_a_metrics_start_past_the_end_is_said_on_screen_and_in_metrics_json(tmp_path, capsys):
    import json

    from cosim.cli import main

    scenario = tmp_path / "late.yaml"
    scenario.write_text((SCENARIOS / "paper_circle.yaml").read_text() + "metrics: {start: 0.5}\n")
    assert main(["run", str(scenario), "--duration", "0.02", "--monolithic", "--out",
                 str(tmp_path / "out")]) == 0
    note = "no recorded points at or after metrics.start = 0.5 s (the run ends at 0.02 s)"
    assert f"eq. 21 tracking error: none, {note}\n" in capsys.readouterr().out
    written = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert written == {"status": "complete", "reason": None, "eq21": None, "note": note,
                       "paper": {"x": [0.0488, 0.0647], "y": [0.053, 0.1347], "contour": [0.079, 0.119]}}


def readme_results() -> dict[str, dict[str, tuple[float, float]]]:
    """The README's Results table: scenario file -> index -> (mean, std), as printed."""
    text = (REPO / "README.md").read_text()
    table = text[text.index("## Results"):text.index("What they say:")]
    rows = {}
    for match in re.finditer(r"^\| `(\w+)\.yaml`[^|]*\|(.+)\|$", table, flags=re.M):
        cells = [c.strip() for c in match.group(2).split("|")]
        rows[match.group(1)] = {key: tuple(float(v) for v in cell.split(" / "))
                                for key, cell in zip(("x", "y", "contour"), cells)}
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper", "paper_circle", "paper_circle_gains_swapped", "paper_circle_error_inputs"])
def test_the_readme_results_table_is_what_the_scenarios_give(name, fmu_dir, request):
    from cosim.runs.cosimulation import simulate
    from cosim.scenario.scenario_loader import load_scenario

    printed = readme_results()[name]
    if name == "paper_circle":                                    # the shipped scenario, run once for the session
        metrics = request.getfixturevalue("paper_circle_run").metrics
    else:
        metrics = simulate(load_scenario(SCENARIOS / f"{name}.yaml"), fmu_dir).metrics
    for key, (mean, std) in printed.items():
        assert (f"{metrics[key]['mean']:.4f}", f"{metrics[key]['std']:.4f}") == (f"{mean:.4f}", f"{std:.4f}"), key


def test_the_readme_results_table_has_every_paper_scenario():
    assert set(readme_results()) == {p.stem for p in SCENARIOS.glob("paper*.yaml")}
