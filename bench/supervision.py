"""What supervision costs: `cosim run`'s worker process against the co-simulation in this process.

Issue 11 sets the targets: at most 0.15 s per run and 1 us per macro step.
For each duration the bench runs interleaved pairs (A, B, A, B, ...) in one
process pinned to one core (it re-executes itself under ``taskset -c CORE``):

- A: ``simulate(scenario)``, in-process, rows in a ``RecordingObserver``;
- B: ``run_supervised(scenario, ...)``, as ``cosim run`` does it: a forked worker
  records into a ``BlockRecorder``, announces its FMI calls in a shared
  ``Heartbeat``, and the rows are read back into a DataFrame.

The machine is noisy (+-20 % between identical runs), so the figures are medians
of the paired differences B - A (and ratios B / A), of wall time and of CPU time
(getrusage: this process, plus the worker once waited for).  Per run = the
intercept and per step = the slope of those medians against the number of macro
steps, with a 90 % bootstrap interval over the pairs; the targets are judged on
wall time.  A microsecond per step is well under 1 % of a step, below what
whole runs resolve here, so the micro-measurements (timeit, medians of
interleaved repeats) add up what a step costs on the supervised path alone: a
row observed and read back, the heartbeat writes of the step's FMI calls (shared
against plain) and the supervisor's polling, which takes CPU from the core it
shares with the worker.  Everything goes to ``OUT/supervision.json``.

    .venv/bin/python bench/supervision.py [--scenario FILE] [--durations S S] [--pairs N N] [--out DIR]
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import statistics
import sys
import tempfile
import time
import timeit
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from common import add_pin_arguments, machine, paired, pin_as_asked

from cosim.atomic_files import write_json
from cosim.master.block_recorder import BlockRecorder, RecordedBlock
from cosim.master.fmi.heartbeat import CallStatistics, Heartbeat
from cosim.master.observers import RecordingObserver
from cosim.processes import supervisor
from cosim.processes.stop_signals import StopSignals
from cosim.runs.cosimulation import simulate
from cosim.runs.run_result import RunResult
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import Scenario, with_overrides

TARGET_PER_RUN_S = 0.15
TARGET_PER_STEP_S = 1e-6
# -- whole runs ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Timing:
    """One run: wall time, CPU time of every process it used, and the CPU time of the supervising process."""

    wall: float
    cpu: float
    supervisor_cpu: float


def _cpu(who: int) -> float:
    usage = resource.getrusage(who)
    return usage.ru_utime + usage.ru_stime


def timed_in_process(scenario: Scenario, fmu_dir: Path | None) -> tuple[Timing, RunResult]:
    cpu, started = _cpu(resource.RUSAGE_SELF), time.perf_counter()
    result = simulate(scenario, fmu_dir)
    wall = time.perf_counter() - started
    return Timing(wall, _cpu(resource.RUSAGE_SELF) - cpu, 0.0), result


def timed_supervised(scenario: Scenario, fmu_dir: Path | None) -> tuple[Timing, RunResult]:
    """As ``cosim run`` runs it (``cli._run_one``), rows read back included; the empty workdir is made untimed.

    The worker's CPU time counts once it has been waited for (``RUSAGE_CHILDREN``).
    """
    with tempfile.TemporaryDirectory(prefix="bench_supervision_") as workdir:
        own, children, started = _cpu(resource.RUSAGE_SELF), _cpu(resource.RUSAGE_CHILDREN), time.perf_counter()
        result = supervisor.run_supervised(scenario, fmu_dir, Path(workdir), StopSignals(), step_timeout=60)
        result = dataclasses.replace(result, series=result.results)    # the rows read back from the block
        wall = time.perf_counter() - started
        own = _cpu(resource.RUSAGE_SELF) - own
        return Timing(wall, own + _cpu(resource.RUSAGE_CHILDREN) - children, own), result


def _checked(result: RunResult, steps: int, what: str) -> None:
    if result.status != "complete" or len(result.results) != steps + 1:
        raise SystemExit(f"error: the {what} run did not complete ({result.status}, {len(result.results)} rows "
                         f"for {steps} steps): {result.reason}")


def paired_runs(scenario: Scenario, pairs: int, fmu_dir: Path | None) -> dict:
    """``pairs`` interleaved (in-process, supervised) runs of ``scenario``; medians of the differences and ratios."""
    steps = round(scenario.duration / scenario.step)
    a_runs, b_runs, calls = [], [], 0
    for _ in range(pairs):
        a, a_result = timed_in_process(scenario, fmu_dir)
        b, b_result = timed_supervised(scenario, fmu_dir)
        _checked(a_result, steps, "in-process")
        _checked(b_result, steps, "supervised")
        a_runs.append(a)
        b_runs.append(b)
        calls = sum(c["calls"] for c in a_result.details["fmi_calls"].values())
    figures = {"duration_s": scenario.duration, "steps": steps, "pairs": pairs, "fmi_calls": calls,
               "columns": len(a_result.results.columns) - 1,
               "supervisor_cpu_median_s": statistics.median(b.supervisor_cpu for b in b_runs)}
    for kind in ("wall", "cpu"):
        a_times = [getattr(a, kind) for a in a_runs]
        b_times = [getattr(b, kind) for b in b_runs]
        compared = paired(a_times, b_times)
        figures[kind] = {"in_process_s": a_times, "supervised_s": b_times,
                         "in_process_median_s": statistics.median(a_times),
                         "supervised_median_s": statistics.median(b_times),
                         "difference_median_s": compared["difference_median"],
                         "difference_quartiles_s": compared["difference_quartiles"],
                         "ratio_median": compared["ratio_median"], "ratio_quartiles": compared["ratio_quartiles"]}
    return figures


def fit(runs: Sequence[dict], kind: str, resamples: int = 2000) -> dict:
    """Per run (intercept) and per step (slope) of the least-squares line through the median ``kind``
    ("wall" or "cpu") differences against the steps, with 90 % bootstrap intervals.

    The bootstrap draws each duration's pairs again with replacement, so the interval shows how far
    the noise of these few pairs moves the medians, hence the line.
    """
    steps = [r["steps"] for r in runs]
    slope, intercept = np.polyfit(steps, [r[kind]["difference_median_s"] for r in runs], 1)
    rng = np.random.default_rng(0)
    medians = []                                   # one row per duration, one column per resample
    for r in runs:
        d = np.subtract(r[kind]["supervised_s"], r[kind]["in_process_s"])
        medians.append(np.median(d[rng.integers(0, len(d), size=(resamples, len(d)))], axis=1))
    slopes, intercepts = np.polyfit(steps, np.array(medians), 1)
    return {"per_run_s": float(intercept), "per_step_s": float(slope),
            "per_run_interval90_s": [float(q) for q in np.quantile(intercepts, [0.05, 0.95])],
            "per_step_interval90_s": [float(q) for q in np.quantile(slopes, [0.05, 0.95])]}


# -- micro-measurements -------------------------------------------------------------------------
@dataclass
class Timed:
    """A statement for timeit, the names it uses, and what prepares fresh state before each repeat (untimed)."""

    statement: str
    names: dict
    setup: Callable[[dict], None] | None = None

    def per_call(self, number: int) -> float:
        if self.setup is not None:
            self.setup(self.names)
        return timeit.timeit(self.statement, globals=self.names, number=number) / number


def per_call(timed: Timed, number: int, repeats: int) -> float:
    """Seconds per execution: the median over ``repeats`` timeit runs of ``number`` executions."""
    return statistics.median(timed.per_call(number) for _ in range(repeats))


def paired_per_call(first: Timed, second: Timed, number: int, repeats: int) -> tuple[float, float, float]:
    """As ``per_call`` for both, their repeats interleaved; and the median of the paired differences first - second."""
    pairs = [(first.per_call(number), second.per_call(number)) for _ in range(repeats)]
    return (statistics.median(a for a, _ in pairs), statistics.median(b for _, b in pairs),
            statistics.median(a - b for a, b in pairs))


def recorder_costs(columns: int, rows: int, repeats: int) -> dict:
    """Per row: observe into a BlockRecorder against a RecordingObserver, and reading each back as a DataFrame."""
    names = [f"c{i}" for i in range(columns)]
    values = np.linspace(0.0, 1.0, columns)

    def fresh(make: Callable[[], BlockRecorder | RecordingObserver]) -> Callable[[dict], None]:
        def setup(scope: dict) -> None:
            if "recorder" in scope:
                scope["recorder"].finish()      # a BlockRecorder's file is truncated by the next one
            scope["recorder"] = make()
            scope["recorder"].start(names)
            scope["observe"] = scope["recorder"].observe
        return setup

    with tempfile.TemporaryDirectory(prefix="bench_supervision_") as folder:
        path = Path(folder) / "rows.block"
        block = Timed("observe(0.5, v)", {"v": values}, fresh(lambda: BlockRecorder(path, rows + 2)))
        memory = Timed("observe(0.5, v)", {"v": values}, fresh(lambda: RecordingObserver(initial_rows=rows + 2)))
        block_observe, memory_observe, observe_difference = paired_per_call(block, memory, rows, repeats)
        block.names["recorder"].finish()
        block_read, memory_read, read_difference = paired_per_call(
            Timed("RecordedBlock(path).to_dataframe()", {"RecordedBlock": RecordedBlock, "path": path}),
            Timed("recorder.to_dataframe()", memory.names), 1, repeats)
    return {"columns": columns, "rows": rows, "block_recorder_observe_s": block_observe,
            "recording_observer_observe_s": memory_observe, "observe_difference_s": observe_difference,
            "block_read_back_per_row_s": block_read / rows,
            "recording_observer_to_dataframe_per_row_s": memory_read / rows,
            "read_back_difference_per_row_s": read_difference / rows}


def heartbeat_costs(number: int, repeats: int) -> dict:
    """Per FMI call: the heartbeat word written into a shared mapping and into a plain structure; the statistics."""
    shared, plain = Heartbeat.shared(), Heartbeat()
    code = shared.code(shared.register("x"), "fmi2DoStep")
    shared_write, plain_write, difference = paired_per_call(Timed("beat.call = code", {"beat": shared, "code": code}),
                                                            Timed("beat.call = code", {"beat": plain, "code": code}),
                                                            number, repeats)
    stats = per_call(Timed("started = perf_counter(); stats.add('fmi2DoStep', perf_counter() - started, 0.1)",
                           {"stats": CallStatistics(), "perf_counter": time.perf_counter}), number, repeats)
    return {"heartbeat_shared_write_s": shared_write, "heartbeat_plain_write_s": plain_write,
            "heartbeat_difference_s": difference, "call_statistics_add_with_perf_counter_s": stats}


def fork_cost(repeats: int) -> float:
    """A fork of this process, the child's ``os._exit`` and the wait for it: part of every supervised run."""
    def once() -> None:
        pid = os.fork()
        if pid == 0:
            os._exit(0)
        os.waitpid(pid, 0)
    return per_call(Timed("once()", {"once": once}), 1, repeats)


def _watching_cpu(seconds: float) -> float:
    """CPU seconds that ``supervisor._watch`` spends on a child that sleeps ``seconds`` (a poll every ``POLL`` s)."""
    pid = os.fork()
    if pid == 0:
        time.sleep(seconds)
        os._exit(0)
    cpu = _cpu(resource.RUSAGE_SELF)
    supervisor._watch(pid, Heartbeat.shared(), StopSignals(), step_timeout=60)
    return _cpu(resource.RUSAGE_SELF) - cpu


def polling_cost(seconds: float) -> float:
    """CPU seconds per second of run that the supervisor's polling takes from the core it shares with the worker:
    watching a child that sleeps ``seconds`` against one that exits at once (the fixed part: pidfd, wait)."""
    return (_watching_cpu(seconds) - _watching_cpu(0.0)) / seconds


# -- the whole bench ----------------------------------------------------------------------------
def measure(scenario_path: str, durations: Sequence[float], pairs: Sequence[int], fmu_dir: Path | None = None,
            micro_rows: int = 20000, micro_calls: int = 200000, micro_repeats: int = 15,
            poll_seconds: float = 2.0, warm_up: bool = True) -> dict:
    """Every figure of the bench, as written to supervision.json (see the module's docstring).

    ``warm_up``: one untimed run of each kind first (imports, caches and the page cache warmed for both).
    """
    base = load_scenario(scenario_path)
    if warm_up:
        warm = with_overrides(base, duration=min(durations))
        timed_in_process(warm, fmu_dir)
        timed_supervised(warm, fmu_dir)
    runs = [paired_runs(with_overrides(base, duration=d), n, fmu_dir) for d, n in zip(durations, pairs)]
    wall, cpu = fit(runs, "wall"), fit(runs, "cpu")
    shortest, longest = min(runs, key=lambda r: r["steps"]), max(runs, key=lambda r: r["steps"])
    calls_per_step = (longest["fmi_calls"] - shortest["fmi_calls"]) / (longest["steps"] - shortest["steps"])
    seconds_per_step = longest["wall"]["in_process_median_s"] / longest["steps"]
    recorders = recorder_costs(runs[0]["columns"], micro_rows, micro_repeats)
    beats = heartbeat_costs(micro_calls, micro_repeats)
    polling = polling_cost(poll_seconds)
    explained = (recorders["observe_difference_s"] + recorders["read_back_difference_per_row_s"]
                 + calls_per_step * beats["heartbeat_difference_s"] + polling * seconds_per_step)
    micro = {**recorders, **beats, "fmi_calls_per_step": calls_per_step, "fork_and_wait_s": fork_cost(micro_repeats),
             "polling_cpu_per_second_s": polling, "polling_per_step_s": polling * seconds_per_step,
             "supervised_per_step_explained_s": explained,
             "instrumentation_per_step_s": calls_per_step * (beats["heartbeat_plain_write_s"]
                                                             + beats["call_statistics_add_with_perf_counter_s"])}
    targets = {}
    for key, target in (("per_run", TARGET_PER_RUN_S), ("per_step", TARGET_PER_STEP_S)):
        targets[key] = {"target_s": target, "wall": _verdict(target, wall[f"{key}_s"], wall[f"{key}_interval90_s"]),
                        "cpu": _verdict(target, cpu[f"{key}_s"], cpu[f"{key}_interval90_s"])}
        targets[key]["met"] = targets[key]["wall"]["met"]
    targets["per_step"]["micro"] = {"measured_s": explained, "met": explained <= TARGET_PER_STEP_S}
    return {"date": date.today().isoformat(),
            "machine": machine(),
            "scenario": scenario_path, "step_s": base.step, "coupling": base.coupling, "runs": runs,
            "wall_fit": wall, "cpu_fit": cpu, "micro": micro, "targets": targets}


def _verdict(target: float, measured: float, interval: Sequence[float]) -> dict:
    """Met: the median estimate is within the target; conclusive: the whole 90 % interval is on the same side."""
    met = measured <= target
    return {"measured_s": measured, "interval90_s": list(interval), "met": met,
            "conclusive": (interval[1] <= target) if met else (interval[0] > target)}


def print_table(figures: dict) -> None:
    runs, micro, targets, machine = figures["runs"], figures["micro"], figures["targets"], figures["machine"]
    us = 1e6
    print(f"supervision cost: {figures['scenario']}, step {figures['step_s']:g} s, {figures['coupling']}; "
          f"{machine['cpus']} cores, pinned to {machine['pinned_to_cores']}; medians of interleaved pairs")
    print(f"{'':4} {'duration s':>10} {'steps':>6} {'pairs':>5} {'in-process s':>12} {'supervised s':>12} "
          f"{'B - A s':>8} {'[q1, q3]':>18} {'B / A':>6}")
    for kind in ("wall", "cpu"):
        for r in runs:
            k = r[kind]
            q1, q3 = k["difference_quartiles_s"]
            print(f"{kind:4} {r['duration_s']:10g} {r['steps']:6d} {r['pairs']:5d} {k['in_process_median_s']:12.3f} "
                  f"{k['supervised_median_s']:12.3f} {k['difference_median_s']:8.3f} [{q1:7.3f}, {q3:7.3f}] "
                  f"{k['ratio_median']:6.3f}")
    for key, label, scale, unit in (("per_run", "per run ", 1, "s"), ("per_step", "per step", us, "us")):
        target = targets[key]
        for kind in ("wall", "cpu"):
            v = target[kind]
            lo, hi = (x * scale for x in v["interval90_s"])
            verdict = ("met" if v["met"] else "NOT met") + ("" if v["conclusive"] else
                                                            " (inconclusive: the interval straddles the target)")
            print(f"{label if kind == 'wall' else '':8}  {kind:4} {v['measured_s'] * scale:7.3f} {unit:2} "
                  f"(90 % interval {lo:7.3f} .. {hi:7.3f}), target {target['target_s'] * scale:g} {unit}: {verdict}")
    print(f"micro-measurements, medians of repeats (us):\n"
          f"  per row of {micro['columns']} values:  observe  BlockRecorder {micro['block_recorder_observe_s'] * us:.3f}"
          f"  RecordingObserver {micro['recording_observer_observe_s'] * us:.3f}"
          f"  difference {micro['observe_difference_s'] * us:+.3f}\n"
          f"                           read back  RecordedBlock {micro['block_read_back_per_row_s'] * us:.3f}"
          f"  to_dataframe {micro['recording_observer_to_dataframe_per_row_s'] * us:.3f}"
          f"  difference {micro['read_back_difference_per_row_s'] * us:+.3f}\n"
          f"  per FMI call:  heartbeat.call = code  shared {micro['heartbeat_shared_write_s'] * us:.3f}"
          f"  plain {micro['heartbeat_plain_write_s'] * us:.3f}"
          f"  difference {micro['heartbeat_difference_s'] * us:+.3f};"
          f"  CallStatistics.add + perf_counter {micro['call_statistics_add_with_perf_counter_s'] * us:.3f}\n"
          f"  polling: {micro['polling_cpu_per_second_s'] * 1e3:.3f} ms CPU per second of run, "
          f"{micro['polling_per_step_s'] * us:.3f} per step\n"
          f"  per step ({micro['fmi_calls_per_step']:.1f} FMI calls): supervision (observe, read back, heartbeat, "
          f"polling) {micro['supervised_per_step_explained_s'] * us:+.3f}, target 1: "
          f"{'met' if targets['per_step']['micro']['met'] else 'NOT met'}; heartbeat and statistics (both paths) "
          f"{micro['instrumentation_per_step_s'] * us:.3f}\n"
          f"  per run:  fork + os._exit + waitpid {micro['fork_and_wait_s'] * us:.0f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="scenarios/paper_circle.yaml")
    parser.add_argument("--durations", type=float, nargs=2, default=[0.4, 4.0], metavar="S",
                        help="the two run durations (default: 0.4 4, i.e. 2,000 and 20,000 steps of 2e-4 s)")
    parser.add_argument("--pairs", type=int, nargs=2, default=[15, 12], metavar="N",
                        help="interleaved pairs per duration (default: 15 12)")
    add_pin_arguments(parser)
    parser.add_argument("--out", default="results/bench")
    args = parser.parse_args(argv)
    if min(args.pairs) < 1 or args.durations[0] == args.durations[1]:
        parser.error("--pairs must be at least 1 and the two --durations must differ")
    pin_as_asked(args)
    figures = measure(args.scenario, args.durations, args.pairs)
    print_table(figures)
    print(f"wrote {write_json(Path(args.out) / 'supervision.json', figures)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
