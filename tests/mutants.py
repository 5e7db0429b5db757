"""Planted bugs, and whether the suite catches each (``make mutants``; not part of ``make test``).

Each mutant replaces one piece of code (it must occur exactly once) in a copy of
the working tree, and runs the tests that should catch it there; the FMUs are
built from the copy's sources by the tests' own session fixture.  A mutant is
killed when a test fails.  The list holds the bugs that a mutation audit once
found uncaught: none of them may survive.  Prints a table, writes
``results/mutants.json`` and exits 1 if any mutant survives.

    python tests/mutants.py [NAME ...]      # all, or the named mutants
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: the Reference FMUs beside this checkout, which the copies' tests use (``conftest.REFERENCE_FMUS``)
REFERENCE_FMUS = Path(os.environ.get("COSIM_REFERENCE_FMUS", REPO.parent / "shared" / "fixtures" / "reference-fmus"))
#: the compiled step loop's source: every copy builds it, as ``pip install`` does, and a mutant of it again
COMPILED = "cosim/master/kernel/step_block.c"


@dataclass(frozen=True)
class Mutant:
    name: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]


MUTANTS = (
    Mutant("eq21-contour-as-sum", "cosim/xy/metrics.py", 'moments["contour"].add(np.hypot(ex, ey))',
           'moments["contour"].add(np.abs(ex) + np.abs(ey))', ("tests/test_metrics.py",)),
    Mutant("eq21-std-as-variance", "cosim/xy/metrics.py", '"std": math.sqrt(self.m2 / self.n)',
           '"std": self.m2 / self.n', ("tests/test_metrics.py",)),
    Mutant("eq21-sample-divisor", "cosim/xy/metrics.py", '"std": math.sqrt(self.m2 / self.n)',
           '"std": math.sqrt(self.m2 / (self.n - 1))', ("tests/test_metrics.py",)),
    Mutant("error-norm-mean", "cosim/master/algorithms/error_control.py",
           "error = float(np.max(np.abs(small - big) / scale)) if small.size else 0.0",
           "error = float(np.mean(np.abs(small - big) / scale)) if small.size else 0.0",
           ("tests/master/test_error_control.py",)),
    Mutant("accept-up-to-2", "cosim/master/algorithms/error_control.py", "if error <= 1.0 or size == self._low:",
           "if error <= 2.0 or size == self._low:",
           ("tests/test_master_fmus.py::test_error_control_meets_its_tolerance_with_fewer_steps_than_a_fixed_step",)),
    Mutant("sources-at-step-end", "cosim/master/manipulators.py", "values = host.source_values(tick)",
           "values = host.source_values(tick + 1)", ("tests/master/test_manipulators.py",)),
    Mutant("friction-times-J", "cosim/models/stage.py",
           "- load_torque - (fc * s + stribeck * exp(-((v / vs) ** 2)) * s + kv * v)) / j",
           "- load_torque - j * (fc * s + stribeck * exp(-((v / vs) ** 2)) * s + kv * v)) / j",
           ("tests/test_physics_by_hand.py",)),
    Mutant("pid-kd-on-position-error", "cosim/models/pid.py", "p.kd * error[1]", "p.kd * error[0]",
           ("tests/test_physics_by_hand.py",)),
    Mutant("tunable-parameter-ignored", "fmus/xystage_slave.py",
           "        elif name in self.parameter_names:\n            self.params_dirty = True",
           "        elif name in self.parameter_names:\n            pass", ("tests/test_physics_by_hand.py",)),
    Mutant("rk4-wrong-weights", "cosim/models/integrators.py",
           "x + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4), v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)",
           "x + sixth * (v + 3.0 * v2 + 1.0 * v3 + v4), v + sixth * (a1 + 3.0 * a2 + 1.0 * a3 + a4)",
           ("tests/test_physics_by_hand.py",)),
    Mutant("adaptive-law-first-column-of-P", "cosim/models/adaptive_fuzzy.py", "self.p_n = self.P[:, -1].copy()",
           "self.p_n = self.P[:, 0].copy()", ("tests/test_physics_by_hand.py",)),
    # the master's own units, on mock instances
    Mutant("no-initial-settling", "cosim/master/execution.py", "for _ in range(len(self.instances)):",
           "for _ in range(0):", ("tests/master",)),
    Mutant("parameters-after-initialization-mode", "cosim/master/execution.py",
           "            instance.set_values(spec.parameters)\n            instance.setup(self.start_time, self.stop_time)\n"
           "            instance.enter_initialization_mode()",
           "            instance.setup(self.start_time, self.stop_time)\n            instance.enter_initialization_mode()\n"
           "            instance.set_values(spec.parameters)", ("tests/master",)),
    Mutant("saved-states-never-freed", "cosim/master/execution.py", "self.instances[name].free_state(state)", "pass",
           ("tests/master",)),
    Mutant("sources-evaluated-once-per-run", "cosim/master/execution.py", "if tick != self._sources_tick:",
           "if self._sources_tick is None:", ("tests/master",)),
    # foreign FMUs run as FMPy runs them (issue 28)
    Mutant("step-of-constant-length", "cosim/master/execution.py",
           "length = self.timebase.time(start_tick + step_ticks) - time", "length = step_ticks * self.timebase.tick",
           ("tests/test_foreign_fmus.py",)),
    Mutant("compiled-step-of-constant-length", "cosim/master/kernel/steps.py",
           "[end - start for start, end in zip(times[:-1], times[1:])]",
           "[(end - start) * self.parts.timebase.tick for start, end in zip(ticks[:-1], ticks[1:])]",
           ("tests/test_foreign_fmus.py",)),
    Mutant("no-last-sample", "cosim/master/execution.py",
           "if end is None or not self._last_sample(ended, end, points[-1]):", "if True:",
           ("tests/test_foreign_fmus.py",)),
    Mutant("grid-times-of-the-fine-tick", "cosim/master/timebase.py", "if self.per_step > 1:", "if False:",
           ("tests/test_foreign_fmus.py",)),
    # the FMUs' guard layer (issue 29), built into the copy's FMUs by the tests' session fixture
    Mutant("guard-any-call-in-any-state", "fmus/fmi2_guard.c", "    if (g->state & mask)\n        return 1;",
           "    if (mask)\n        return 1;", ("tests/test_strict_host.py::test_every_call_gets_the_status_fmi_2_0_asks_for_and_a_refused_one_changes_nothing",)),
    Mutant("guard-uri-not-decoded", "fmus/fmi2_guard.c", "        if (*p == '%' && path != location) {",
           "        if (0) {", ("tests/test_strict_host.py::test_every_form_of_a_file_uri_finds_a_folder_of_any_name",)),
    Mutant("guard-outputs-settable", "fmus/fmi2_guard.c", '"an output, which no host may set";', "NULL;",
           ("tests/test_strict_host.py::test_every_call_gets_the_status_fmi_2_0_asks_for_and_a_refused_one_changes_nothing",)),
    # the compiled step loop (built again for each mutant of its C), against the Python path
    Mutant("compiled-jacobi-takes-the-newest", COMPILED,
           "(p->jacobi ? producer->out_start : producer->out_values)[h[2]]", "producer->out_values[h[2]]",
           ("tests/test_compiled_steps.py",)),
    Mutant("compiled-jacobi-newest-other-systems", COMPILED,
           "(p->jacobi ? producer->out_start : producer->out_values)[h[2]]", "producer->out_values[h[2]]",
           ("tests/test_compiled_topologies.py",)),
    Mutant("compiled-perturbation-other-systems", COMPILED, "values[in->offsets[2 * k]] +=",
           "values[in->offsets[2 * k]] =", ("tests/test_compiled_topologies.py",)),
    Mutant("compiled-history-other-systems", "cosim/master/kernel/steps.py",
           "range(max(0, entry.samples - DEPTH), entry.samples)", "range(entry.samples - 1, entry.samples)",
           ("tests/test_compiled_topologies.py",)),
    Mutant("compiled-pins-ignored", COMPILED, "values[in->pin_positions[k]] = in->pin_values[k];", ";",
           ("tests/test_compiled_steps.py",)),
    Mutant("compiled-perturbation-replaces", COMPILED, "values[in->offsets[2 * k]] +=", "values[in->offsets[2 * k]] =",
           ("tests/test_compiled_steps.py",)),
    Mutant("compiled-stop-ignored", COMPILED, "if (*p->stop) {", "if (0) {", ("tests/test_compiled_steps.py",)),
    Mutant("compiled-history-newest-only", "cosim/master/kernel/steps.py",
           "range(max(0, entry.samples - DEPTH), entry.samples)", "range(entry.samples - 1, entry.samples)",
           ("tests/test_compiled_steps.py",)),
)


def tracked_copy(into: Path) -> Path:
    """The working tree's files that git does not ignore (uncommitted ones included), copied into ``into``."""
    files = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                           capture_output=True, check=True).stdout
    for name in filter(None, files.decode().split("\0")):
        target = into / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, target)
    return into


def build_compiled(tree: Path) -> None:
    """The tree's compiled step loop, built by ``pip install`` from its ``setup.py`` and put into the tree."""
    with tempfile.TemporaryDirectory(prefix="cosim_mutant_build_") as target:
        subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-compile", "--target",
                        target, str(tree)], check=True, capture_output=True)
        built = list((Path(target) / Path(COMPILED).parent).glob("_step_block*.so"))
        if not built:
            raise SystemExit(f"the compiled step loop of {tree} was not built (is there a C compiler?)")
        for library in built:
            shutil.copy2(library, tree / Path(COMPILED).parent / library.name)


def run_tests(tree: Path, tests: tuple[str, ...]) -> tuple[bool, str, float]:
    """(passed, the first failing test or error line, seconds)."""
    started = time.perf_counter()
    env = {**os.environ, "PYTHONPATH": str(tree), "COSIM_REFERENCE_FMUS": str(REFERENCE_FMUS)}
    done = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
                          cwd=tree, env=env, capture_output=True, text=True)
    lines = (done.stdout + done.stderr).splitlines()
    first = next((line for line in lines if line.startswith(("FAILED", "ERROR"))), lines[-1] if lines else "")
    return done.returncode == 0, first, time.perf_counter() - started


def main(names: list[str]) -> int:
    chosen = [m for m in MUTANTS if not names or m.name in names]
    unknown = set(names) - {m.name for m in MUTANTS}
    if unknown:
        print(f"unknown mutants: {', '.join(sorted(unknown))}; known: {', '.join(m.name for m in MUTANTS)}")
        return 2
    rows = []
    with tempfile.TemporaryDirectory(prefix="cosim_mutants_") as tmp:
        pristine = tracked_copy(Path(tmp) / "pristine")
        build_compiled(pristine)
        tests = tuple(sorted({t for m in chosen for t in m.tests}))
        ok, first, seconds = run_tests(pristine, tests)
        if not ok:
            print(f"the unmutated tree fails its tests ({first}); fix that first")
            return 2
        print(f"unmutated: the {len(tests)} test selections pass ({seconds:.0f} s)")
        for mutant in chosen:
            tree = Path(tmp) / mutant.name
            shutil.copytree(pristine, tree)
            path = tree / mutant.file
            text = path.read_text()
            if text.count(mutant.old) != 1:
                print(f"{mutant.name}: the code to mutate occurs {text.count(mutant.old)} times in {mutant.file}")
                return 2
            path.write_text(text.replace(mutant.old, mutant.new))
            if mutant.file == COMPILED:
                build_compiled(tree)
            passed, first, seconds = run_tests(tree, mutant.tests)
            rows.append({"mutant": mutant.name, "file": mutant.file, "killed": not passed, "by": first,
                         "seconds": round(seconds, 1)})
            print(f"{mutant.name:38} {'killed' if not passed else 'SURVIVED':9} {seconds:6.1f} s  {first[:90]}",
                  flush=True)
            shutil.rmtree(tree)
    out = REPO / "results" / "mutants.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=2) + "\n")
    survivors = [r["mutant"] for r in rows if not r["killed"]]
    print(f"{len(rows) - len(survivors)} of {len(rows)} mutants killed" +
          (f"; survived: {', '.join(survivors)}" if survivors else "") + f"; wrote {out}")
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
