"""The largest stable communication step of a coupling, by bisection over whole-number step counts."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from cosim.processes.supervisor import simulate_or_stop
from cosim.scenario.settings import Scenario, with_overrides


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
