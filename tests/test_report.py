"""The paper reproduction report: every paper scenario on the page, with the numbers of its own runs."""
from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest
from conftest import SCENARIOS

from cosim.studies.report import VARIANTS, write_report
from cosim.xy.metrics import PAPER

#: every test here reads the page of one report run (about 9 s here)
pytestmark = pytest.mark.slow

PAPER_SCENARIOS = sorted(p.stem for p in SCENARIOS.glob("paper*.yaml"))


@pytest.fixture(scope="module")
def report(fmu_dir, tmp_path_factory):
    """Every paper scenario run for 0.1 s: what the page shows of its runs does not depend on their length, and
    at 0.1 s each eq. 21 figure still tells the runs apart (co-simulation and monolithic differ in the fourth
    decimal, as over 0.4 s); 0.4 s took a third more CPU time, mostly in the monolithic solves."""
    out = tmp_path_factory.mktemp("report")
    return write_report(out, SCENARIOS, fmu_dir, duration=0.1)


def _row(text: str, label: str) -> list[str]:
    (line,) = [l for l in text.splitlines() if l.startswith(f"| {label} |")]
    return re.findall(r"(\d+\.\d{4}) / (\d+\.\d{4})", line)


def test_the_page_shows_the_paper_and_every_scenario_with_the_numbers_of_its_runs(report):
    text = report.read_text()
    assert _row(text, "**the paper (reported)**") == [(f"{m:.4f}", f"{s:.4f}") for m, s in PAPER.values()]
    assert len(PAPER_SCENARIOS) >= 4
    for name in PAPER_SCENARIOS:
        for kind, label in (("cosim", f"`{name}` co-simulation (gauss-seidel, 0.0002 s)"),
                            ("monolithic", f"`{name}` monolithic")):
            saved = json.loads((report.parent / name / kind / "metrics.json").read_text())["eq21"]
            assert _row(text, label) == [(f"{saved[k]['mean']:.4f}", f"{saved[k]['std']:.4f}") for k in PAPER]
            for figure in ("contour.png", "axes.png"):
                assert (report.parent / name / kind / figure).stat().st_size > 10_000
        assert f"]({name}/cosim/contour.png)" in text


def test_the_page_lists_the_ambiguities_with_the_effect_of_each_reading(report):
    text = report.read_text()
    section = text.split("## Where the paper is ambiguous")[1].split("## Figures")[0]
    items = re.findall(r"^\d+\. \*\*", section, flags=re.M)
    assert len(items) >= 9
    assert section.count("Contour mean / std") >= 7
    for variant in VARIANTS:
        assert f"({variant.short})" in section
        assert f"`paper_circle`, {variant.label} (monolithic)" in text
    assert "trusted horizon" in text


def test_report_refuses_a_folder_without_paper_scenarios(tmp_path):
    done = subprocess.run([sys.executable, "-m", "cosim", "report", "--scenarios", str(tmp_path), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "no paper*.yaml scenario files" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists()


def test_a_scenario_without_eq21_values_is_shown_as_such_not_a_traceback(fmu_dir, tmp_path):
    folder = tmp_path / "scenarios"
    folder.mkdir()
    text = (SCENARIOS / "paper_circle.yaml").read_text().replace("fmu_dir", "#") + "\nmetrics: {start: 5}\n"
    (folder / "paper_circle.yaml").write_text(text)
    page = write_report(tmp_path / "out", folder, fmu_dir, duration=0.02).read_text()
    assert "| `paper_circle` monolithic | - | - | - |" in page
    assert "no eq. 21 values to compare" in page
