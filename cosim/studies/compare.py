"""Cross-check co-simulation against the monolithic reference.

The monolithic model is solved once, at the union of every run's
communication points; each co-simulation run (one coupling, one step) is
compared with it on the run's own grid.  For each run: per compared signal
the max-abs and RMS difference, the observed convergence order against the
next larger step of the same coupling, the change in the eq. 21 metrics,
whether it diverged (and when), and its wall time.  On request the largest
stable step of each coupling is bisected for.

The reference is solved a second time with tolerances 100 times looser.
The two agree up to the *trusted horizon*, the first time their positions
differ by more than ``trust_tolerance``.  The adaptive loop of the paper
bursts: at times it amplifies any perturbation, a solver's round-off
included, by orders of magnitude within tens of milliseconds.  Past that
time no reference is better than any co-simulation.  So the differences
and orders are measured up to the trusted horizon, and the whole-run
maximum is reported beside them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from cosim.errors import CosimError, RunInterrupted, SimulationDiverged
from cosim.master.algorithms import events
from cosim.processes.case_job import CaseJob
from cosim.processes.executor import Backend, Report, default_workers, run_cases
from cosim.processes.local_pool import LocalPool
from cosim.processes.stop_signals import StopSignals
from cosim.runs.manifest import fmu_identity
from cosim.runs.run_options import RunOptions
from cosim.runs.run_result import RunResult
from cosim.scenario.settings import COUPLINGS, Scenario, with_overrides
from cosim.studies.stable_step import StableStep, find_stable_step
from cosim.studies.sweep_table import check_cases
from cosim.xy import monolithic
from cosim.xy.metrics import INDEXES
from cosim.xy.names import POSITIONS
from cosim.xy.xy_system import build_system

#: The default steps, as multiples of the scenario's own step.
DEFAULT_STEP_FACTORS = (4.0, 2.0, 1.0, 0.5)


@dataclass
class CaseResult:
    coupling: str
    step: float
    status: str                      # "complete", "diverged" or "failed"
    reason: str | None
    diverged_at: float | None
    wall_time: float
    #: per signal: (max-abs, RMS) difference from the monolithic result up to the trusted horizon
    errors: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: per signal: max-abs difference over the whole run
    max_abs_full: dict[str, float] = field(default_factory=dict)
    #: per signal: observed order against the next larger complete step of the same coupling
    order: dict[str, float] = field(default_factory=dict)
    #: co-simulation minus monolithic, per eq. 21 index ("x.mean", ..., "contour.std")
    metric_deltas: dict[str, float] = field(default_factory=dict)


@dataclass
class Comparison:
    scenario: Scenario
    reference: RunResult
    trusted_until: float
    trust_tolerance: float
    cases: list[CaseResult]
    stable_steps: list[StableStep] = field(default_factory=list)

    def table(self) -> pd.DataFrame:
        """One row per run; errors, orders and metric changes as flat columns."""
        rows = []
        for c in self.cases:
            row = {"coupling": c.coupling, "step": c.step, "status": c.status, "diverged_at": c.diverged_at,
                   "wall_time_s": c.wall_time}
            for signal, (max_abs, rms) in c.errors.items():
                row[f"max_abs[{signal}]"] = max_abs
                row[f"rms[{signal}]"] = rms
                row[f"max_abs_full[{signal}]"] = c.max_abs_full[signal]
            row.update({f"order[{s}]": p for s, p in c.order.items()})
            row.update({f"delta[{k}]": v for k, v in c.metric_deltas.items()})
            rows.append(row)
        return pd.DataFrame(rows)


def default_steps(scenario: Scenario) -> tuple[float, ...]:
    return tuple(scenario.step * f for f in DEFAULT_STEP_FACTORS)


def union_grid(scenario: Scenario, steps: Sequence[float]) -> np.ndarray:
    """Every communication point of every step (breakpoints included), each computed as the execution does."""
    system = build_system(scenario)
    return np.unique(np.concatenate([events.communication_times(system, scenario.duration, h) for h in steps]))


def _reference_rows(times: np.ndarray, reference: pd.DataFrame) -> np.ndarray:
    """Row of ``reference`` at each of ``times`` (nearest, and checked to be the same time)."""
    t_ref = reference["time"].to_numpy()
    right = np.searchsorted(t_ref, times).clip(1, len(t_ref) - 1)
    rows = np.where(np.abs(t_ref[right - 1] - times) <= np.abs(t_ref[right] - times), right - 1, right)
    if np.any(np.abs(t_ref[rows] - times) > 1e-9 * np.maximum(1.0, np.abs(times))):
        raise CosimError("the monolithic reference was not computed at this run's communication points")
    return rows


def differences(run: pd.DataFrame, reference: pd.DataFrame, signals: Sequence[str],
                until: float = math.inf) -> dict[str, tuple[float, float]]:
    """Max-abs and RMS difference per signal, at the run's communication points up to ``until``."""
    t = run["time"].to_numpy()
    keep = t <= until
    rows = _reference_rows(t[keep], reference)
    result = {}
    for signal in signals:
        d = np.abs(run[signal].to_numpy()[keep] - reference[signal].to_numpy()[rows])
        result[signal] = (float(d.max()), float(np.sqrt(np.mean(d * d))))
    return result


def trusted_horizon(reference: pd.DataFrame, check: pd.DataFrame, tolerance: float,
                    signals: Sequence[str] = POSITIONS) -> float:
    """The last time before two solutions of the reference first differ by more than ``tolerance``."""
    spread = np.max([np.abs(reference[s].to_numpy() - check[s].to_numpy()) for s in signals], axis=0)
    t = reference["time"].to_numpy()
    beyond = np.flatnonzero(spread > tolerance)
    return float(t[-1]) if beyond.size == 0 else float(t[max(beyond[0] - 1, 0)])


#: The re-solve that estimates the reference's own error is this many times looser.
CHECK_LOOSENING = 100.0
DEFAULT_TRUST_TOLERANCE = 1e-6


@dataclass
class Reference:
    """The monolithic reference, its looser re-solve, and how far the two agree."""

    result: RunResult
    check: RunResult
    trusted_until: float
    trust_tolerance: float


def reference_jobs(scenario: Scenario, settings: monolithic.SolverSettings,
                   times: np.ndarray | None = None) -> list[CaseJob]:
    """The two monolithic solves of the reference (``settings`` and 100x looser), as jobs for the executor."""
    return [CaseJob(f"{scenario.name} {label}", scenario,
                    RunOptions(monolithic=True, method=s.method, rtol=s.rtol, atol=s.atol), times=times)
            for label, s in (("monolithic", settings), ("monolithic check", settings.loosened(CHECK_LOOSENING)))]


def cosimulation_job(scenario: Scenario, fmu_dir: Path | None, key: str | None = None) -> CaseJob:
    """A co-simulation of ``scenario`` as a job whose rows come back (no folder)."""
    fmus = tuple(fmu_identity(i.name, i.fmu) for i in build_system(scenario, fmu_dir).instances)
    return CaseJob(key or scenario.name, scenario, RunOptions(fmu_dir=str(fmu_dir) if fmu_dir else None), fmus)


def results_of(results: list[RunResult], stops: StopSignals) -> dict[str, RunResult]:
    """Every case's result by its key; a signal, or a case interrupted, stops the study (nothing is written)."""
    if stops.received is not None:
        raise RunInterrupted(f"{stops.reason}: the study stopped, nothing was written", stops.exit_code)
    for result in results:
        if isinstance(result.error, RunInterrupted):
            raise result.error
    return {result.key: result for result in results}


def reference_from(scenario: Scenario, results: list[RunResult], trust_tolerance: float) -> Reference:
    """The reference from its two solves (``reference_jobs``); a failed solve is a ``MonolithicError``."""
    for result in results:
        if result.status != "complete":
            raise monolithic.MonolithicError(f"{scenario.path}: the monolithic reference failed: {result.reason}")
    return Reference(results[0], results[1], trusted_horizon(results[0].results, results[1].results, trust_tolerance),
                     trust_tolerance)


def observed_orders(cases: Sequence[CaseResult]) -> None:
    """Fill ``order``: log(e1/e2)/log(h1/h2) between successive complete steps of one coupling."""
    for coupling in {c.coupling for c in cases}:
        runs = sorted((c for c in cases if c.coupling == coupling and c.status == "complete"),
                      key=lambda c: -c.step)
        for coarse, fine in zip(runs, runs[1:]):
            if not coarse.step > fine.step:
                continue
            for signal, (e_fine, _) in fine.errors.items():
                e_coarse = coarse.errors[signal][0]
                if e_fine > 0.0 and e_coarse > 0.0:
                    fine.order[signal] = math.log(e_coarse / e_fine) / math.log(coarse.step / fine.step)


def metric_deltas(run: dict | None, reference: dict | None) -> dict[str, float]:
    if run is None or reference is None:
        return {}
    return {f"{key}.{stat}": run[key][stat] - reference[key][stat] for key in INDEXES for stat in ("mean", "std")}


def _case(scenario: Scenario, result: RunResult, reference: RunResult, signals: Sequence[str],
          trusted_until: float) -> CaseResult:
    error = result.error
    if result.status == "complete":
        full = differences(result.results, reference.results, signals)
        return CaseResult(scenario.coupling, scenario.step, "complete", None, None, result.wall_time,
                          differences(result.results, reference.results, signals, trusted_until),
                          {s: e[0] for s, e in full.items()}, {},
                          metric_deltas(result.metrics, reference.metrics))
    status = "diverged" if isinstance(error, SimulationDiverged) else "failed"
    return CaseResult(scenario.coupling, scenario.step, status, result.reason,
                      error.time if isinstance(error, SimulationDiverged) else None, result.wall_time)


def compared_signals(scenario: Scenario, columns: Sequence[str]) -> list[str]:
    """The model's outputs (and recorded variables); the sources are the same signals in both."""
    sources = {s.name for s in build_system(scenario).sources}
    return [c for c in columns if c != "time" and c not in sources]


def compare(scenario: Scenario, steps: Sequence[float] | None = None, couplings: Sequence[str] = COUPLINGS,
            fmu_dir: Path | None = None, settings: monolithic.SolverSettings = monolithic.SolverSettings(),
            trust_tolerance: float = DEFAULT_TRUST_TOLERANCE, stable_step: bool = False, rel_tol: float = 0.02,
            log: Callable[[str], None] = lambda _: None, backend: Backend | None = None,
            report: Report = lambda _: None) -> Comparison:
    """The reference's two solves and every (coupling, step) co-simulation as independent cases on ``backend``
    (default: a local pool of the usable cores); the stable-step bisection after them, one probe at a time (each
    probe's step depends on the last's outcome)."""
    by_count = {round(scenario.duration / h): h for h in (steps or default_steps(scenario))}   # one run per step
    steps = tuple(sorted(by_count.values(), reverse=True))
    runs = [with_overrides(scenario, step=h, coupling=c) for c in couplings for h in steps]  # checks each timing
    check_cases([scenario], fmu_dir, monolithic=False)         # a bad parameter: exit 2 before anything runs
    check_cases([scenario], fmu_dir, monolithic=True)
    references = reference_jobs(scenario, settings, union_grid(scenario, steps))
    jobs = references + [cosimulation_job(run, fmu_dir, f"{run.coupling} step {run.step:.6g}") for run in runs]
    log(f"monolithic reference ({settings.method}, rtol {settings.rtol:g}, atol {settings.atol:g}) and "
        f"{len(runs)} co-simulations ...")
    with StopSignals() as stops:
        results = results_of(run_cases(jobs, backend or LocalPool(default_workers()), stops, report), stops)
    ref = reference_from(scenario, [results[j.key] for j in references], trust_tolerance)
    reference, trusted_until = ref.result, ref.trusted_until
    log(f"  reference {reference.wall_time + ref.check.wall_time:.1f} s; trusted up to t = {trusted_until:.4g} s")
    cases = []
    for job, run in zip(jobs[len(references):], runs):
        result = results[job.key]
        signals = compared_signals(run, result.results.columns)
        cases.append(_case(run, result, reference, signals, trusted_until))
        log(f"{run.coupling} step {run.step:.4g}: {cases[-1].status}, {result.wall_time:.1f} s")
    observed_orders(cases)
    comparison = Comparison(scenario, reference, trusted_until, trust_tolerance, cases)
    if stable_step:
        for coupling in couplings:
            mine = [c for c in cases if c.coupling == coupling]
            stable = max((c.step for c in mine if c.status == "complete"), default=None)
            unstable = min((c.step for c in mine if c.status != "complete" and (stable is None or c.step > stable)),
                           default=None)
            log(f"bisecting for the largest stable {coupling} step ...")
            comparison.stable_steps.append(find_stable_step(with_overrides(scenario, coupling=coupling), fmu_dir,
                                                            stable, unstable, rel_tol, log))
    return comparison
