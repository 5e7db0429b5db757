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
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from . import events, monolithic
from .errors import CosimError, RunInterrupted, SimulationDiverged
from .metrics import INDEXES
from .results import write_csv, write_json
from .run import RunResult, simulate, simulate_monolithic
from .scenario import COUPLINGS, Scenario, with_overrides
from .xy_system import build_system

#: The default steps, as multiples of the scenario's own step.
DEFAULT_STEP_FACTORS = (4.0, 2.0, 1.0, 0.5)
#: Signals shown in the printed table; every compared signal is in the CSV and JSON.
HEADLINE = ("stage.x.position", "stage.y.position")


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
class StabilityProbe:
    step: float
    stable: bool
    detail: str


@dataclass
class StableStep:
    coupling: str
    largest_stable: float | None
    smallest_unstable: float | None
    probes: list[StabilityProbe]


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
                    signals: Sequence[str] = HEADLINE) -> float:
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


def solve_reference(scenario: Scenario, settings: monolithic.SolverSettings, times: np.ndarray | None = None,
                    trust_tolerance: float = DEFAULT_TRUST_TOLERANCE) -> Reference:
    """Solve the monolithic model twice (``settings`` and 100x looser) and find the trusted horizon."""
    results = []
    for s in (settings, settings.loosened(CHECK_LOOSENING)):
        result = simulate_monolithic(scenario, s, times)
        if isinstance(result.error, RunInterrupted):
            raise result.error
        if result.status != "complete":
            raise monolithic.MonolithicError(f"{scenario.path}: the monolithic reference failed: {result.reason}")
        results.append(result)
    return Reference(results[0], results[1], trusted_horizon(results[0].results, results[1].results, trust_tolerance),
                     trust_tolerance)


def simulate_or_stop(scenario: Scenario, fmu_dir: Path | None) -> RunResult:
    """A co-simulation run; an interruption by the user stops the whole study instead of counting as a failure."""
    result = simulate(scenario, fmu_dir)
    if isinstance(result.error, RunInterrupted):
        raise result.error
    return result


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


def find_stable_step(scenario: Scenario, fmu_dir: Path | None, stable: float | None, unstable: float | None,
                     rel_tol: float = 0.02, log: Callable[[str], None] = lambda _: None) -> StableStep:
    """Bisect (geometrically) for the largest step that runs the whole scenario without diverging.

    Steps are ``duration / N`` for integer ``N``, so every probe is a whole
    number of steps.  ``stable`` and ``unstable`` are known brackets, if any.
    """
    probes: list[StabilityProbe] = []

    def probe(step: float) -> bool:
        result = simulate_or_stop(with_overrides(scenario, step=step), fmu_dir)
        ok = result.status == "complete"
        probes.append(StabilityProbe(step, ok, "stable" if ok else result.reason or "failed"))
        log(f"  {scenario.coupling} step {step:.4g}: {'stable' if ok else 'unstable: ' + (result.reason or '')}")
        return ok

    duration = scenario.duration
    n_stable = round(duration / stable) if stable else None
    n_unstable = round(duration / unstable) if unstable else None
    for _ in range(12):                        # widen until both brackets exist
        if n_stable is None:
            n = 2 * n_unstable
            if probe(duration / n):
                n_stable = n
            else:
                n_unstable = n
        elif n_unstable is None:
            n = max(1, n_stable // 2)
            if n == n_stable or duration / n > duration / 4:
                break
            if probe(duration / n):
                n_stable = n
            else:
                n_unstable = n
        else:
            break
    if n_stable is None or n_unstable is None:
        return StableStep(scenario.coupling, duration / n_stable if n_stable else None,
                          duration / n_unstable if n_unstable else None, probes)
    while n_stable - n_unstable > 1 and n_unstable / n_stable < 1.0 - rel_tol:
        n = round(math.sqrt(n_stable * n_unstable))
        n = min(max(n, n_unstable + 1), n_stable - 1)
        if probe(duration / n):
            n_stable = n
        else:
            n_unstable = n
    return StableStep(scenario.coupling, duration / n_stable, duration / n_unstable, probes)


def compare(scenario: Scenario, steps: Sequence[float] | None = None, couplings: Sequence[str] = COUPLINGS,
            fmu_dir: Path | None = None, settings: monolithic.SolverSettings = monolithic.SolverSettings(),
            trust_tolerance: float = DEFAULT_TRUST_TOLERANCE, stable_step: bool = False, rel_tol: float = 0.02,
            log: Callable[[str], None] = lambda _: None) -> Comparison:
    by_count = {round(scenario.duration / h): h for h in (steps or default_steps(scenario))}   # one run per step
    steps = tuple(sorted(by_count.values(), reverse=True))
    runs = [with_overrides(scenario, step=h, coupling=c) for c in couplings for h in steps]  # checks each timing
    log(f"monolithic reference ({settings.method}, rtol {settings.rtol:g}, atol {settings.atol:g}) ...")
    ref = solve_reference(scenario, settings, union_grid(scenario, steps), trust_tolerance)
    reference, trusted_until = ref.result, ref.trusted_until
    log(f"  {reference.wall_time + ref.check.wall_time:.1f} s; trusted up to t = {trusted_until:.4g} s")
    cases = []
    for run in runs:
        result = simulate_or_stop(run, fmu_dir)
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


def _fmt(value: float | None, spec: str = ".3e") -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def format_table(comparison: Comparison) -> str:
    """The printed table: positions' errors and orders, the contour metric change, wall time."""
    head = (f"{'coupling':13} {'step':>9} {'status':>20} {'max|dx|':>10} {'max|dy|':>10} {'rms|dx|':>10} "
            f"{'rms|dy|':>10} {'order x':>7} {'order y':>7} {'full max':>10} {'d mean':>10} {'d std':>10} "
            f"{'wall s':>7}")
    lines = [head]
    for c in comparison.cases:
        status = c.status if c.diverged_at is None else f"diverged t={c.diverged_at:.4g}"
        e = [c.errors.get(s, (None, None)) for s in HEADLINE]
        full = max((c.max_abs_full[s] for s in HEADLINE), default=None) if c.max_abs_full else None
        lines.append(
            f"{c.coupling:13} {c.step:9.3g} {status:>20} {_fmt(e[0][0]):>10} {_fmt(e[1][0]):>10} "
            f"{_fmt(e[0][1]):>10} {_fmt(e[1][1]):>10} {_fmt(c.order.get(HEADLINE[0]), '.2f'):>7} "
            f"{_fmt(c.order.get(HEADLINE[1]), '.2f'):>7} {_fmt(full):>10} "
            f"{_fmt(c.metric_deltas.get('contour.mean'), '+.2e'):>10} "
            f"{_fmt(c.metric_deltas.get('contour.std'), '+.2e'):>10} {c.wall_time:7.1f}")
    solver = comparison.reference.details["solver"]
    lines += [
        f"dx, dy: stage positions, co-simulation minus monolithic, up to t = {comparison.trusted_until:.4g} s "
        f"(the trusted horizon: the last point before the reference and its {CHECK_LOOSENING:g}x looser re-solve "
        f"differ by more than {comparison.trust_tolerance:g}); full max: whole run.",
        f"d mean, d std: contour eq. 21 over the whole run, co-simulation minus monolithic.  Reference: "
        f"{solver['method']}, rtol {solver['rtol']:g}, atol {solver['atol']:g}, "
        f"{comparison.reference.wall_time:.1f} s."]
    for s in comparison.stable_steps:
        lines.append(f"largest stable {s.coupling} step: {_fmt(s.largest_stable, '.4g')} "
                     f"(first unstable {_fmt(s.smallest_unstable, '.4g')}, {len(s.probes)} probe runs)")
    return "\n".join(lines)


def to_json(comparison: Comparison) -> dict:
    s = comparison.scenario
    ref = comparison.reference
    return {
        "scenario": str(s.path), "name": s.name, "duration": s.duration,
        "reference": {**ref.details, "wall_time_s": ref.wall_time, "eq21": ref.metrics},
        "trusted_until": comparison.trusted_until, "trust_tolerance": comparison.trust_tolerance,
        "cases": [_finite(asdict(c)) for c in comparison.cases],
        "stable_steps": [asdict(st) for st in comparison.stable_steps],
    }


def _finite(data: dict) -> dict:
    """JSON has no NaN: an order that cannot be computed is left out, not written as NaN."""
    data["order"] = {k: v for k, v in data["order"].items() if math.isfinite(v)}
    return data


def write_comparison(comparison: Comparison, out_dir: Path) -> list[Path]:
    from .plots import convergence_plot

    out_dir = Path(out_dir)
    return [write_csv(out_dir / "comparison.csv", comparison.table()),
            write_json(out_dir / "comparison.json", to_json(comparison)),
            convergence_plot(comparison, out_dir / "convergence.png")]
