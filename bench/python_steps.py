"""The master's Python path (``COSIM_COMPILED_STEPS=0``): its time per step against a baseline commit's, in one run.

Issue 26 (part 3): the readable Python path and the C block are the step's two implementations; the fused
per-instance closure and the FMU's one-frame exchanger were retired if the Python path stays within 1.3x of
fc5366e's time per step.  This measures it: ``paper_circle.yaml``, ``circle_multirate.yaml`` and
``circle_error_controlled.yaml`` (its time per accepted step) run in this
process's Python with ``COSIM_COMPILED_STEPS=0``, once with this checkout's ``cosim`` and once with the
baseline's (``git archive`` of ``--baseline``, default fc5366e, imported instead through ``PYTHONPATH``), each in
a fresh process pinned to one core, the two trees interleaved for ``--pairs`` pairs (which goes first
alternating).  Both use the FMUs in ``build/fmus`` (the same bytes: the slaves did not change).

A run's time per step is the difference of two in-process runs' wall times, ``--duration`` and a tenth of it,
over the difference of their step counts: loading and instantiating the FMUs cancel.  The figure is the median of
the paired ratios ours / baseline (``common.paired``), with quartiles; printed and written to
``OUT/python_steps.json``.

    .venv/bin/python bench/python_steps.py [--pairs N] [--duration S] [--baseline COMMIT] [--out DIR] [--no-pin]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from datetime import date
from pathlib import Path

from common import REPO, add_pin_arguments, extract, machine, paired, pin_as_asked

#: the issue's two, and the error-controlled steps, which run in Python always (three inner steps an attempt)
SCENARIOS = ("paper_circle.yaml", "circle_multirate.yaml", "circle_error_controlled.yaml")
#: the commit the Python path is measured against (before the fused closure and the exchanger were retired)
PYTHON_PATH_BASELINE = "fc5366e"
#: the target of issue 26: the Python path within this factor of the baseline's time per step
TARGET = 1.3

#: run in a fresh process: the scenario at two durations in this process, the time per step between them
_CHILD = """
import json, sys, time
from pathlib import Path
try:
    from cosim.runs.cosimulation import simulate
    from cosim.scenario.scenario_loader import load_scenario
except ImportError:                                    # the baseline's layout
    from cosim.studies.run import simulate
    from cosim.scenario.loader import load_scenario
from cosim.scenario.settings import with_overrides

scenario_file, duration, fmu_dir = sys.argv[1], float(sys.argv[2]), Path(sys.argv[3])
base = load_scenario(scenario_file)
walls, steps = [], []
for length in (duration / 10, duration):
    run = simulate(with_overrides(base, duration=length), fmu_dir)
    assert run.status == "complete", run.reason
    assert run.details["stepping"].startswith("python"), run.details["stepping"]
    walls.append(run.wall_time)
    steps.append(run.details["step_control"]["accepted_steps"] if base.step_control else round(length / base.step))
print(json.dumps({"per_step_s": (walls[1] - walls[0]) / (steps[1] - steps[0]), "steps": steps,
                  "wall_s": walls}))
"""


def per_step(tree: Path, scenario: str, duration: float, fmu_dir: Path) -> dict:
    """One measurement of ``scenario`` with the ``cosim`` package of ``tree``, on the Python path."""
    env = {**os.environ, "PYTHONPATH": str(tree), "COSIM_COMPILED_STEPS": "0"}
    done = subprocess.run([sys.executable, "-c", _CHILD, str(REPO / "scenarios" / scenario), str(duration),
                           str(fmu_dir)], env=env, capture_output=True, text=True, cwd=tree, check=False)
    if done.returncode != 0:
        raise SystemExit(f"error: {scenario} with {tree}: {done.stderr.strip()[-2000:]}")
    return json.loads(done.stdout)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=10, help="interleaved pairs per scenario (default: 10)")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds of the longer run")
    parser.add_argument("--baseline", default=PYTHON_PATH_BASELINE, help="the commit to compare with")
    parser.add_argument("--fmu-dir", type=Path, default=REPO / "build" / "fmus")
    parser.add_argument("--out", type=Path, default=REPO / "results" / "bench")
    add_pin_arguments(parser)
    args = parser.parse_args()
    pin_as_asked(args)
    figures = {"date": date.today().isoformat(), "machine": machine(), "baseline": args.baseline,
               "duration_s": args.duration, "pairs": args.pairs, "target_ratio": TARGET, "scenarios": {}}
    with tempfile.TemporaryDirectory(prefix="cosim_bench_python_steps_") as folder:
        baseline = extract(args.baseline, Path(folder), ["cosim"])
        for scenario in SCENARIOS:
            ours, theirs = [], []
            for pair in range(args.pairs):
                order = ((REPO, ours), (baseline, theirs)) if pair % 2 else ((baseline, theirs), (REPO, ours))
                for tree, into in order:
                    into.append(per_step(tree, scenario, args.duration, args.fmu_dir)["per_step_s"])
            figure = paired(theirs, ours)
            figures["scenarios"][scenario] = {"ours_per_step_s": ours, "baseline_per_step_s": theirs, **figure}
            print(f"{scenario}: {figure['ratio_median']:.3f}x the baseline's time per step "
                  f"(quartiles {figure['ratio_quartiles'][0]:.3f} to {figure['ratio_quartiles'][1]:.3f}; "
                  f"ours {sorted(ours)[len(ours) // 2] * 1e6:.1f} us, {args.baseline}'s "
                  f"{sorted(theirs)[len(theirs) // 2] * 1e6:.1f} us), target <= {TARGET}x", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "python_steps.json").write_text(json.dumps(figures, indent=2) + "\n")
    print(f"wrote {args.out / 'python_steps.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
