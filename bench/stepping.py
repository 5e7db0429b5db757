"""Fixed against error-controlled communication steps on a paper scenario.

For each run: macro steps taken, rejected steps, FMU steps per instance (an
error-controlled attempt costs three: one of h and two of h/2), wall time, and
the largest position difference from the monolithic reference.  The ratios compare the
error-controlled runs with the fixed-step run that has the same or a smaller
error, in the same process and on the same machine.

    .venv/bin/python bench/stepping.py [--scenario FILE] [--duration S] [--out DIR]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from cosim.atomic_files import write_json
from cosim.master.algorithms.error_control import StepControl
from cosim.runs.cosimulation import simulate
from cosim.runs.monolithic_run import simulate_monolithic
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides
from cosim.studies.compare import differences

POSITIONS = ["stage.x.position", "stage.y.position"]
FIXED_STEPS = (4e-4, 2e-4, 1e-4, 5e-5, 2.5e-5)
TOLERANCES = (1e-2, 1e-3, 1e-4)


def position_error(run, scenario) -> float:
    reference = simulate_monolithic(scenario, times=run.results["time"].to_numpy()).results
    return max(e[0] for e in differences(run.results, reference, POSITIONS).values())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="scenarios/paper_circle.yaml")
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--out", default="results/bench")
    args = parser.parse_args(argv)
    scenario = with_overrides(load_scenario(args.scenario), duration=args.duration)
    rows = []
    for h in FIXED_STEPS:
        run = simulate(with_overrides(scenario, step=h))
        rows.append({"mode": "fixed", "setting": h, "steps": len(run.results) - 1, "rejected": 0,
                     "fmu_steps": len(run.results) - 1,
                     "wall_s": run.wall_time, "error": position_error(run, scenario) if run.status == "complete"
                     else float("nan"), "status": run.status})
    for tol in TOLERANCES:
        control = StepControl(rtol=tol, atol=tol, min_step=2.5e-5, max_step=6.4e-4)
        run = simulate(dataclasses.replace(scenario, step_control=control))
        log = run.step_log.to_dataframe()
        rows.append({"mode": "error-controlled", "setting": tol, "steps": int(log["accepted"].sum()),
                     "rejected": int((~log["accepted"]).sum()),
                     "fmu_steps": 3 * len(log),          # each attempt: one step of h and two of h/2
                     "wall_s": run.wall_time,
                     "error": position_error(run, scenario), "status": run.status})
    fixed = [r for r in rows if r["mode"] == "fixed" and r["status"] == "complete"]
    print(f"{scenario.name}, {args.duration:g} s, {scenario.coupling}; error: max |position - monolithic| [rad]")
    print(f"{'mode':17} {'setting':>8} {'steps':>7} {'rejected':>8} {'FMU steps':>9} {'wall s':>7} {'error':>9}   "
          f"vs fixed step with <= error")
    for r in rows:
        line = (f"{r['mode']:17} {r['setting']:8.2g} {r['steps']:7d} {r['rejected']:8d} {r['fmu_steps']:9d} "
                f"{r['wall_s']:7.2f} {r['error']:9.2e}")
        if r["mode"] == "error-controlled":
            match = next((f for f in fixed if f["error"] <= r["error"]), None)
            if match:
                r["baseline_step"] = match["setting"]
                r["step_ratio"] = match["steps"] / r["steps"]
                r["fmu_step_ratio"] = match["fmu_steps"] / r["fmu_steps"]
                r["wall_ratio"] = match["wall_s"] / r["wall_s"]
                line += (f"   {match['setting']:g} s: {r['step_ratio']:.1f}x fewer macro steps, "
                         f"{r['fmu_step_ratio']:.1f}x fewer FMU steps, {r['wall_ratio']:.2f}x the speed")
            else:
                line += "   (no fixed step in the list is as accurate)"
        print(line)
    path = write_json(Path(args.out) / "stepping.json", {"scenario": args.scenario, "duration": args.duration,
                                                        "rows": [{k: (None if v != v else v) for k, v in r.items()}
                                                                 for r in rows]})
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
