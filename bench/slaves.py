"""The FMU slaves' own Python, called directly with no FMI, against the code of a baseline commit in the same run.

Issue 12 (part 3): the slaves of this checkout's ``fmus/`` (with ``cosim/models``) and those of ``--baseline``
(default 22a4049, before the lean FMUs; its ``fmus/`` and ``cosim/models`` taken with ``git archive``) are
staged as ``cosim build-fmus`` stages them and imported side by side in one process pinned to one core.  The
inputs of a closed loop of this checkout's slaves on ``paper_circle`` (stage, controller_x) are recorded, then
replayed into fresh instances of both in lockstep (step k of one version, then of the other, which goes first
alternating), each call timed with ``perf_counter`` (its cost is in both), summed over blocks of 500 steps:

- the stage's ``do_step`` (target at most 0.45x the baseline's);
- a controller's output and step: ``get_real(i_q)`` and ``do_step`` (target at most 0.5x);
- pythonfmu's ``set_real`` of the stage's four inputs and ``get_real`` of its four outputs, per call.

Figures are medians of the per-block ratios ours/baseline (``common.paired``); the replays' largest differences
in the stage's positions and the controller's ``i_q`` say whether the order of floating-point operations
changed.  Printed and written to ``OUT/slaves.json``.

    .venv/bin/python bench/slaves.py [--duration S] [--rounds N] [--baseline COMMIT] [--out DIR] [--no-pin]
"""
from __future__ import annotations

import argparse
import importlib
import json
import shutil
import statistics
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

from common import BASELINE, REPO, add_pin_arguments, extract, machine, paired, pin_as_asked

from cosim.fmu_build import FMU_SOURCES
from cosim.scenario.scenario_loader import load_scenario
from cosim.xy.names import controller_name, disturbance, reference, reference_velocity
from cosim.xy.xy_system import build_system

#: what of the baseline commit the slaves need
SLAVE_PATHS = ("fmus", "cosim/models")
TARGETS = {"stage_do_step": 0.45, "controller_output_and_step": 0.5}
MODELS = ("XYStage", "AdaptiveFuzzyController")
STAGE_IN = ("x.i_q", "y.i_q", "x.T_L", "y.T_L")
STAGE_OUT = ("x.position", "x.velocity", "y.position", "y.velocity")
CONTROLLER_IN = ("position", "velocity", "reference_position", "reference_velocity")
US = 1e6


def stage_tree(root: Path, staging: Path) -> dict[str, type]:
    """The slave classes of the tree ``root`` (its ``fmus/`` and ``cosim/models``), staged into ``staging`` and
    imported; their module names are then taken out of ``sys.modules`` so that another tree can be imported."""
    staging.mkdir(parents=True)
    classes = {}
    sys.path.insert(0, str(staging))
    try:
        for source in FMU_SOURCES:
            if source.model_name not in MODELS:
                continue
            stem = Path(source.slave_file).stem
            shutil.copy2(root / "fmus" / source.slave_file, staging / source.slave_file)
            lib = staging / f"{stem}_lib"
            shutil.copytree(root / "cosim" / "models", lib / "models", ignore=shutil.ignore_patterns("__pycache__"))
            shutil.copy2(root / "fmus" / "slave_support.py", lib / "support.py")
            (lib / "__init__.py").write_text("")
            classes[source.model_name] = getattr(importlib.import_module(stem), source.model_name)
    finally:
        sys.path.remove(str(staging))
        for name in [m for m in sys.modules if m.split(".")[0].split("_lib")[0] in
                     {Path(s.slave_file).stem for s in FMU_SOURCES}]:
            del sys.modules[name]
    return classes


def opened(cls: type, name: str):
    slave = cls(instance_name=name, resources=None, visible=False)
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return slave, {v.name: vr for vr, v in slave.vars.items()}


def record_inputs(classes: dict[str, type], steps: int, step: float) -> tuple[list, list]:
    """The stage's and controller_x's inputs at each step of a closed loop of ``classes`` on paper_circle (the
    Y axis driven by its controller too): what the replays feed both versions."""
    system = build_system(load_scenario(REPO / "scenarios" / "paper_circle.yaml"))
    value = {s.name: s.value for s in system.sources}
    stage, svr = opened(classes["XYStage"], "stage")
    cx, cvr = opened(classes["AdaptiveFuzzyController"], controller_name("x"))
    cy, _ = opened(classes["AdaptiveFuzzyController"], controller_name("y"))
    sin, sout = [svr[n] for n in STAGE_IN], [svr[n] for n in STAGE_OUT]
    cin, cout = [cvr[n] for n in CONTROLLER_IN], [cvr["i_q"]]
    out = stage.get_real(sout)
    stage_inputs, controller_inputs = [], []
    for k in range(steps):
        t = k * step
        xin = [out[0], out[1], value[reference("x")](t), value[reference_velocity("x")](t)]
        cx.set_real(cin, xin)
        cy.set_real(cin, [out[2], out[3], value[reference("y")](t), value[reference_velocity("y")](t)])
        sin_k = [cx.get_real(cout)[0], cy.get_real(cout)[0], value[disturbance("x")](t), value[disturbance("y")](t)]
        controller_inputs.append(xin)
        stage_inputs.append(sin_k)
        stage.set_real(sin, sin_k)
        stage.do_step(t, step)
        cx.do_step(t, step)
        cy.do_step(t, step)
        out = stage.get_real(sout)
    return stage_inputs, controller_inputs


class Replay:
    """A fresh stage and controller_x of one version, fed the recorded inputs one step at a time; the time of each
    measured part summed per block of steps."""

    PARTS = ("stage_do_step", "controller_output_and_step", "set_real_4", "get_real_4")

    def __init__(self, classes: dict[str, type], step: float) -> None:
        self.step = step
        self.stage, svr = opened(classes["XYStage"], "stage")
        self.ctrl, cvr = opened(classes["AdaptiveFuzzyController"], controller_name("x"))
        self.sin, self.sout = [svr[n] for n in STAGE_IN], [svr[n] for n in STAGE_OUT]
        self.cin, self.cout = [cvr[n] for n in CONTROLLER_IN], [cvr["i_q"]]
        self.spent = dict.fromkeys(self.PARTS, 0.0)
        self.positions: list[tuple[float, float]] = []
        self.commands: list[float] = []

    def advance(self, k: int, stage_input: list[float], controller_input: list[float]) -> None:
        clock, t = time.perf_counter, k * self.step
        t0 = clock()
        self.stage.set_real(self.sin, stage_input)
        t1 = clock()
        self.stage.do_step(t, self.step)
        t2 = clock()
        out = self.stage.get_real(self.sout)
        t3 = clock()
        self.ctrl.set_real(self.cin, controller_input)
        t4 = clock()
        u = self.ctrl.get_real(self.cout)[0]
        self.ctrl.do_step(t, self.step)
        t5 = clock()
        spent = self.spent
        spent["set_real_4"] += t1 - t0
        spent["stage_do_step"] += t2 - t1
        spent["get_real_4"] += t3 - t2
        spent["controller_output_and_step"] += t5 - t4
        self.positions.append((out[0], out[2]))
        self.commands.append(u)

    def block(self, steps: int) -> dict[str, float]:
        """Microseconds per call of each part since the last block; starts the next."""
        figures = {key: value / steps * US for key, value in self.spent.items()}
        self.spent = dict.fromkeys(self.PARTS, 0.0)
        return figures


def measure(duration: float, rounds: int, baseline: str) -> dict:
    """``rounds`` replays of both versions in lockstep (step k of one, then of the other, the first alternating),
    each cut into blocks of 500 steps: a pair of figures per block, so a busy machine's slow spells hit both."""
    step = load_scenario(REPO / "scenarios" / "paper_circle.yaml").step
    steps = round(duration / step)
    block = min(500, steps)
    with tempfile.TemporaryDirectory(prefix="cosim_bench_slaves_") as folder:
        old = stage_tree(extract(baseline, Path(folder) / "baseline", SLAVE_PATHS), Path(folder) / "baseline_staged")
        new = stage_tree(REPO, Path(folder) / "ours_staged")
        stage_inputs, controller_inputs = record_inputs(new, steps, step)
        blocks = {"baseline": [], "ours": []}
        for r in range(rounds + 1):                     # round 0 warms up both
            pair = {"baseline": Replay(old, step), "ours": Replay(new, step)}
            for k, inputs in enumerate(zip(stage_inputs, controller_inputs)):
                for name in (("baseline", "ours") if k % 2 else ("ours", "baseline")):
                    pair[name].advance(k, *inputs)
                if (k + 1) % block == 0 and r:
                    for name in blocks:
                        blocks[name].append(pair[name].block(block))
    figures = {}
    for key in Replay.PARTS:
        a, b = [f[key] for f in blocks["baseline"]], [f[key] for f in blocks["ours"]]
        figures[key] = {"baseline_us": statistics.median(a), "ours_us": statistics.median(b),
                        **paired(a, b), "target_ratio": TARGETS.get(key)}
    old_run, new_run = pair["baseline"], pair["ours"]
    return {"date": date.today().isoformat(), "machine": machine(), "baseline": baseline, "steps": steps,
            "rounds": rounds, "pairs": len(blocks["ours"]), "figures": figures,
            "largest_differences": {
                "stage_position": max(abs(p - q) for a, b in zip(old_run.positions, new_run.positions)
                                      for p, q in zip(a, b)),
                "controller_i_q": max(abs(p - q) for p, q in zip(old_run.commands, new_run.commands))}}


def print_table(result: dict) -> None:
    print(f"the slaves' Python, no FMI: ours against {result['baseline']}, {result['steps']} steps, "
          f"{result['rounds']} rounds in lockstep, medians of {result['pairs']} paired blocks")
    print(f"{'':28} {'baseline us':>11} {'ours us':>9} {'ratio':>7} {'target':>7}")
    for key, f in result["figures"].items():
        target = "" if f["target_ratio"] is None else f"<= {f['target_ratio']:g}"
        print(f"{key:28} {f['baseline_us']:11.2f} {f['ours_us']:9.2f} {f['ratio_median']:7.3f} {target:>7}")
    d = result["largest_differences"]
    print(f"largest differences from the baseline: stage position {d['stage_position']:.3g}, "
          f"controller i_q {d['controller_i_q']:.3g}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=1.0, help="seconds of paper_circle replayed (default: 1)")
    parser.add_argument("--rounds", type=int, default=7, help="rounds of both versions (default: 7)")
    parser.add_argument("--baseline", default=BASELINE, help=f"the commit to compare with (default: {BASELINE})")
    add_pin_arguments(parser)
    parser.add_argument("--out", default="results/bench")
    args = parser.parse_args(argv)
    if args.rounds < 1 or not args.duration > 0:
        parser.error("--rounds must be at least 1 and --duration > 0")
    pin_as_asked(args)
    result = measure(args.duration, args.rounds, args.baseline)
    print_table(result)
    out = Path(args.out) / "slaves.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
