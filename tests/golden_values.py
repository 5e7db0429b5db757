"""The golden values of issue 12 part 4 (results unchanged by the speed-ups).

``tests/golden.json`` holds them, written by this script from the code of the commit that made the controller's
``u = theta^T xi`` an exactly rounded sum (``math.fsum``) instead of numpy's dot, so that they are the same on every
CPU.  Until then they were e611531's (before the lean FMUs), with numpy's dot, whose OpenBLAS kernel depends on the
CPU: e611531's figures are reproduced by the exact sum within 2.2e-16 for the positions and the 1 s runs, and within
5e-4 at full length but for ``circle_error_controlled`` (x std 2.66e-3 off), whose 10 s figures e611531's own code
gives 2.67e-3 apart on two CPUs (the Intel host that wrote them and an AMD EPYC) — the step control turns
round-off into other accepted steps.  Written again when each fmi2DoStep began to get ``t(n+1) - t(n)`` of the grid
instead of the constant ``h`` (issue 28): the positions moved by 6.2e-15 at most, the 1 s figures by round-off, and
the 10 s ones where the sharp friction decides a stick differently at a reversal (3.162 s): ``paper_circle``'s X
mean 0.09724 to 0.09677, std 0.03951 to 0.04027.


    .venv/bin/python tests/golden_values.py write            # short runs: what tests/test_results_unchanged.py checks
    .venv/bin/python tests/golden_values.py write --full     # adds every scenario at its own duration (~4 min)
    .venv/bin/python tests/golden_values.py check --full     # today's code against both sets (exit 1 if off)

* ``positions``: ``paper_circle``'s stage positions every 0.02 s up to its first stick (3.16 s);
  they must agree within ``POSITION_TOLERANCE``.
* ``eq21_short``: every eq. 21 figure of every shipped scenario (each case of a sweep) run for
  ``SHORT_DURATION`` seconds (the test's budget is about a minute; every scenario at its own duration takes
  about four); a system of its own without eq. 21 gives its final recorded positions instead.
* ``eq21_full``: the same at each scenario's own duration (``--full``).
  Both within ``EQ21_TOLERANCE`` (the loop's bursts near 8.4 s and 9.6 s amplify round-off: a change in the order of
  floating-point operations moves the 10 s figures by up to about 4e-4).

The FMUs are built from the current sources into a temporary folder (``custom_pid_system`` names its own,
``build/fmus``: run ``make fmus`` first).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from cosim.fmu_build import FMU_SOURCES, build_fmu
from cosim.runs.cosimulation import simulate
from cosim.scenario.settings import Scenario, with_overrides
from cosim.scenario.sweep_cases import load_cases
from cosim.xy.metrics import INDEXES
from cosim.xy.names import POSITIONS

REPO = Path(__file__).resolve().parents[1]
GOLDEN = Path(__file__).with_name("golden.json")
FIRST_STICK = 3.16
POSITION_SAMPLE = 0.02
SHORT_DURATION = 1.0
POSITION_TOLERANCE = 1e-9
EQ21_TOLERANCE = 5e-4


#: shipped scenario files that e611531 did not have: no golden values (the test lists them, so a new one is seen)
ADDED_SINCE = ("robustness.yaml",)


def scenario_cases() -> list[Scenario]:
    """Every shipped scenario that e611531 had, each case of a sweep on its own."""
    return [case for path in sorted((REPO / "scenarios").glob("*.yaml")) if path.name not in ADDED_SINCE
            for case in load_cases(path)]


def positions(fmu_dir: Path) -> dict[str, list[float]]:
    """paper_circle's positions every POSITION_SAMPLE s from 0 to FIRST_STICK."""
    scenario = with_overrides(next(c for c in scenario_cases() if c.name == "paper_circle"), duration=FIRST_STICK)
    frame = _complete(simulate(scenario, fmu_dir)).results
    every = round(POSITION_SAMPLE / scenario.step)
    rows = frame.iloc[::every]
    return {"time": rows["time"].tolist(), **{name: rows[name].tolist() for name in POSITIONS}}


def figures(scenario: Scenario, fmu_dir: Path) -> dict[str, float]:
    """Every eq. 21 figure of one run, flat (``x.mean``, ...); without eq. 21 the last recorded positions."""
    result = _complete(simulate(scenario, fmu_dir))
    if result.metrics is None:
        last = result.results.iloc[-1]
        return {f"final.{name}": float(last[name]) for name in result.results.columns
                if name.endswith(".position")}
    return {f"{key}.{stat}": result.metrics[key][stat] for key in INDEXES for stat in ("mean", "std")}


def all_figures(fmu_dir: Path, duration: float | None) -> dict[str, dict[str, float]]:
    """``figures`` of every case, run for ``duration`` s (None: its own)."""
    out = {}
    for case in scenario_cases():
        shortened = case if duration is None else with_overrides(case, duration=min(duration, case.duration))
        out[case.name] = figures(shortened, fmu_dir)
    return out


def _complete(result):
    if result.status != "complete":
        raise RuntimeError(f"{result.scenario.name}: {result.status}: {result.reason}")
    return result


def deviations(golden: dict, fresh: dict) -> dict[str, float]:
    """The largest |difference| per set (``positions``, ``eq21_short``, ``eq21_full``) present in both."""
    out = {}
    if "positions" in fresh:
        out["positions"] = max(float(np.max(np.abs(np.subtract(golden["positions"][k], fresh["positions"][k]))))
                               for k in golden["positions"])
    for key in ("eq21_short", "eq21_full"):
        if key in fresh and key in golden:
            if set(golden[key]) != set(fresh[key]):
                raise ValueError(f"{key}: cases differ: {sorted(set(golden[key]) ^ set(fresh[key]))}")
            out[key] = max(abs(golden[key][c][f] - fresh[key][c][f]) for c in golden[key] for f in golden[key][c])
    return out


def compute(fmu_dir: Path, full: bool) -> dict:
    values = {"positions": positions(fmu_dir), "eq21_short": all_figures(fmu_dir, SHORT_DURATION)}
    if full:
        values["eq21_full"] = all_figures(fmu_dir, None)
    return values


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=("write", "check"))
    parser.add_argument("--full", action="store_true", help="also every scenario at its own duration")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        for source in FMU_SOURCES:
            build_fmu(source, Path(folder))
        fresh = compute(Path(folder), args.full)
    if args.action == "write":
        old = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {}
        GOLDEN.write_text(json.dumps({**old, **fresh}, indent=1) + "\n")
        return 0
    golden = json.loads(GOLDEN.read_text())
    found = deviations(golden, fresh)
    limits = {"positions": POSITION_TOLERANCE, "eq21_short": EQ21_TOLERANCE, "eq21_full": EQ21_TOLERANCE}
    for key, value in found.items():
        print(f"{key}: largest deviation {value:.3e} (tolerance {limits[key]:g})")
    for key in ("eq21_short", "eq21_full"):
        for case, figures in fresh.get(key, {}).items():
            worst = max(figures, key=lambda f: abs(figures[f] - golden[key][case][f]))
            off = abs(figures[worst] - golden[key][case][worst])
            if off > limits[key]:
                print(f"  {key} {case}: {worst} {golden[key][case][worst]!r} -> {figures[worst]!r} ({off:.3e})")
    return 0 if all(v <= limits[k] for k, v in found.items()) else 1      # a NaN fails too


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
