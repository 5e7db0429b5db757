"""Monte Carlo sweeps: values drawn from the seed (case k the same whatever the number of samples), truncation,
the distributions refused before any case runs, and the study's table, summary and figures."""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from cosim import cli
from cosim.errors import ScenarioError
from cosim.models.ranges import NON_NEGATIVE, POSITIVE, Range
from cosim.scenario.distributions import Distribution
from cosim.scenario.sweep_cases import load_cases

BASE = """name: mc
duration: 0.05
step: 1.0e-3
stage:
  x:
    Fc: {kind: step, time: 0.02, before: 0.15, after: 0.5}
controller: {k1: 10, k2: 1}
contour: {kind: circle, radius: 1, angular_speed: 1}
"""
VARY = """sweep:
  samples: %d
  seed: %d
  vary:
    stage.x.J: {uniform: [2.5e-3, 3.3e-3]}
    stage.y.Fc: {normal: [0.15, 0.02], min: 0.14}
    stage.x.Fc.after: {lognormal: [-1, 0.3], max: 0.4}
    stage.x.Fc.time: {uniform: [0.01, 0.04], round: 1.0e-3}
"""
KEYS = ["stage.x.J", "stage.y.Fc", "stage.x.Fc.after", "stage.x.Fc.time"]


def _cases(tmp_path, samples: int, seed: int = 1, vary: str = VARY):
    path = tmp_path / f"mc_{samples}_{seed}.yaml"
    path.write_text(BASE + (vary % (samples, seed) if "%d" in vary else vary))
    return load_cases(path)


def test_the_same_seed_draws_the_same_values_and_another_seed_others(tmp_path):
    first, again, other = _cases(tmp_path, 5), _cases(tmp_path, 5), _cases(tmp_path, 5, seed=2)
    assert [c.case_values for c in first] == [c.case_values for c in again]
    assert all(a.case_values[k] != b.case_values[k] for a, b in zip(first, other) for k in KEYS[:3])
    assert [c.name for c in first] == [f"mc[#{k}]" for k in range(1, 6)] and [c.sample for c in first] == [1, 2, 3, 4, 5]
    assert list(first[0].case_values) == KEYS                  # the file's order
    # case k draws from child k - 1 of the seed's SeedSequence: one uniform number per key, in the file's order
    u = np.random.default_rng(np.random.SeedSequence(1).spawn(3)[2]).random(4)
    assert first[2].case_values["stage.x.J"] == pytest.approx(2.5e-3 + u[0] * 0.8e-3, rel=1e-15)


def test_case_k_does_not_depend_on_the_number_of_samples(tmp_path):
    few, many = _cases(tmp_path, 3), _cases(tmp_path, 40)
    assert [c.case_values for c in few] == [c.case_values for c in many[:3]]
    assert [c.name for c in few] == [c.name for c in many[:3]]


def test_drawn_values_are_in_the_cases_and_respect_truncation_and_rounding(tmp_path):
    cases = _cases(tmp_path, 200)
    for case in cases:
        values = case.case_values
        assert case.xy.stage_parameters["x.J"] == values["stage.x.J"] and 2.5e-3 <= values["stage.x.J"] <= 3.3e-3
        assert case.xy.stage_parameters["y.Fc"] == values["stage.y.Fc"] >= 0.14
        step = case.xy.stage_signals["x.Fc"]                     # a signal's keys drawn like any other
        assert (step.after, step.time) == (values["stage.x.Fc.after"], values["stage.x.Fc.time"])
        assert 0 < step.after <= 0.4 and 0.01 <= step.time <= 0.04
        assert step.time == float(f"{round(step.time * 1000) / 1000:.15g}")     # on a millisecond
    # the truncated normal's mean is scipy's (inverse-CDF truncation draws the truncated distribution itself)
    drawn = [c.case_values["stage.y.Fc"] for c in cases]
    assert np.mean(drawn) == pytest.approx(stats.truncnorm.mean((0.14 - 0.15) / 0.02, math.inf, 0.15, 0.02), abs=0.003)


def test_inverse_cdf_truncation_keeps_the_bounds_at_the_ends_of_u():
    normal = Distribution("normal", 0.15, 0.02, 0.05, 0.16)
    assert 0.05 <= normal.draw(0.0) == pytest.approx(0.05, rel=1e-12) and normal.draw(1.0 - 2 ** -53) <= 0.16
    assert normal.draw(0.5) == pytest.approx(stats.truncnorm.ppf(0.5, -5, 0.5, 0.15, 0.02), rel=1e-12)
    lognormal = Distribution("lognormal", math.log(0.3), 0.5, 0.05, 1.0)
    assert 0.05 <= lognormal.draw(0.0) == pytest.approx(0.05, rel=1e-12) and lognormal.draw(0.999999) <= 1.0
    assert Distribution("lognormal", math.log(0.3), 0.5).draw(0.5) == pytest.approx(0.3, rel=1e-12)   # median
    assert Distribution("uniform", 1.0, 3.0, 1.5).draw(0.5) == 2.25                 # uniform on [1.5, 3]


def test_ranges_include_open_and_closed_ends():
    assert POSITIVE.includes(Range(0.1, 2.0)) and POSITIVE.includes(Range(0.0, low_open=True))
    assert not POSITIVE.includes(Range(0.0, 1.0)) and not POSITIVE.includes(Range())
    assert NON_NEGATIVE.includes(Range(0.0, 1.0)) and Range().includes(Range())
    assert (str(POSITIVE), str(NON_NEGATIVE), str(Range(0.0, 1.0, True, True))) == ("> 0", ">= 0", "> 0 and < 1")


@pytest.mark.parametrize("entry, message", [
    ("stage.y.J: {normal: [2.8e-3, 1.0e-4]}",
     "line 13, column 5: sweep.vary.stage.y.J: stage.y.J must be > 0, but normal [0.0028, 0.0001] can draw values "
     "outside that range; truncate it with min or max inside the range"),
    ("stage.x.Fc.time: {normal: [0.02, 0.01], max: 0.04}",
     "line 13, column 5: sweep.vary.stage.x.Fc.time: stage.x.Fc.time must be >= 0, but normal [0.02, 0.01], "
     "max: 0.04 can draw values outside that range; truncate it with min or max inside the range"),
    ("controller.k2: {uniform: [0, 2]}",
     "line 13, column 5: sweep.vary.controller.k2: controller.k2 must be > 0, but uniform [0, 2] can draw values "
     "outside that range; truncate it with min or max inside the range"),
])
def test_a_distribution_that_can_leave_the_valid_range_is_refused(tmp_path, entry, message):
    with pytest.raises(ScenarioError) as caught:
        _cases(tmp_path, 3, vary=f"sweep:\n  samples: 3\n  seed: 1\n  vary:\n    {entry}\n")
    assert str(caught.value).endswith(message), str(caught.value)


def test_truncation_or_a_bounded_distribution_inside_the_range_is_accepted(tmp_path):
    cases = _cases(tmp_path, 4, vary="sweep:\n  samples: 4\n  vary:\n    stage.y.J: {normal: [2.8e-3, 1.0e-4], "
                                     "min: 1.0e-3}\n    controller.k2: {lognormal: [0, 0.5]}\n")
    assert all(c.case_values["stage.y.J"] >= 1e-3 and c.case_values["controller.k2"] > 0 for c in cases)


def test_cosim_check_checks_every_case(tmp_path, fmu_dir, capsys):
    path = tmp_path / "mc.yaml"
    path.write_text(BASE + "sweep:\n  samples: 3\n  seed: 4\n  vary:\n    stage.x.J: {uniform: [2.5e-3, 3.3e-3]}\n")
    assert cli.main(["check", str(path), "--fmu-dir", str(fmu_dir)]) == 0
    out = capsys.readouterr().out
    assert [line.split(": valid")[0] for line in out.splitlines() if ": valid" in line] == \
        [f"{path} (mc[#{k}])" for k in (1, 2, 3)]
    # Q = [[50, q12], [q12, 50]] is positive definite for |q12| < 50 only: a check of the case as a whole, made on
    # each case; with seed 0 only case 19 of 20 draws |q12| >= 50
    path.write_text(BASE + "sweep:\n  samples: 20\n  seed: 0\n  vary:\n    controller.q12: {uniform: [-55, 55]}\n")
    assert cli.main(["check", str(path), "--fmu-dir", str(fmu_dir)]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith(f"error: {path} (sweep case #19): line 7, column 1: controller.x: Q = [[q11, q12], "
                                   f"[q12, q22]] must be positive definite, got [[50.0, ")
    assert captured.out == ""                                   # nothing called valid


def test_a_monte_carlo_study_without_figures_writes_its_table_and_summary_and_no_figure(tmp_path, fmu_dir):
    path = tmp_path / "mc.yaml"
    path.write_text(BASE + VARY % (2, 7))
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--fmu-dir", str(fmu_dir), "--no-figures", "--quiet"]) == 0
    assert (pd.read_csv(out / "sweep.csv")["status"] == "complete").all()
    assert (out / "summary.csv").is_file() and (out / "mc[#2]" / "timeseries.csv").is_file()
    assert not list(out.rglob("*.png"))


@pytest.mark.slow
def test_a_monte_carlo_study_writes_its_table_summary_and_figures(tmp_path, fmu_dir, capsys):
    path = tmp_path / "mc.yaml"
    path.write_text(BASE + VARY % (3, 7))
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--fmu-dir", str(fmu_dir)]) == 0
    table = pd.read_csv(out / "sweep.csv")
    assert list(table["case"]) == ["mc[#1]", "mc[#2]", "mc[#3]"] and list(table["sample"]) == [1, 2, 3]
    assert list(table.columns[2:6]) == KEYS and (table["status"] == "complete").all()
    cases = _cases(tmp_path, 3, seed=7)
    assert [table[k][i] for i in range(3) for k in KEYS] == [c.case_values[k] for c in cases for k in KEYS]
    pd.testing.assert_frame_equal(pd.read_parquet(out / "sweep.parquet")[table.columns.drop("reason")],
                                  table.drop(columns="reason"))
    for k in (1, 2, 3):                                 # each case's own eq. 21 is the table's
        metrics = json.loads((out / f"mc[#{k}]" / "metrics.json").read_text())
        assert metrics["eq21"]["contour"]["mean"] == table["contour.mean"][k - 1]
    summary = pd.read_csv(out / "summary.csv").set_index("figure")
    contour = table["contour.mean"].to_numpy()
    assert summary.loc["contour.mean", "n"] == 3
    assert summary.loc["contour.mean", "p50"] == pytest.approx(np.median(contour), rel=1e-12)
    assert summary.loc["contour.mean", "p5"] == pytest.approx(np.quantile(contour, 0.05), rel=1e-12)
    assert summary.loc["contour.mean", "std"] == pytest.approx(np.std(contour, ddof=1), rel=1e-12)
    record = json.loads((out / "summary.json").read_text())
    assert record["complete"] == 3 and record["figures"]["contour.mean"]["p95"] == summary.loc["contour.mean", "p95"]
    for name in ("contour_error_histogram.png", "contour_error_scatter.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    assert f"wrote {out / 'summary.json'}" in printed
    # on screen: the distribution of each figure (the summary's values), not a line per case
    assert "eq. 21 tracking error over the 3 complete of 3 drawn cases (the paper: contour 0.079 / 0.119):" in printed
    line = next(x for x in printed.splitlines() if x.startswith("contour.mean "))
    assert line.split() == ["contour.mean", "3", *(f"{summary.loc['contour.mean', c]:.4f}"
                                                   for c in ("mean", "std", "p5", "p25", "p50", "p75", "p95"))]
    assert "each case beside the paper's" not in printed
    # a case's manifest holds the file's text: its values are drawn again from the seed, the same bytes
    assert cli.main(["rerun", str(out / "mc[#2]")]) == 0
    assert "byte-identical" in capsys.readouterr().out
