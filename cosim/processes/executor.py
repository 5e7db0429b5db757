"""The executor of independent cases: every study hands its cases to one ``run_cases``, on one backend.

A study (a sweep, ``cosim compare``'s steps and couplings, ``cosim report``'s
runs) makes a ``CaseJob`` per case and calls ``run_cases``.  A *backend* runs
the jobs, at most ``workers`` at once, each in a process of its own that runs
``case_job.run_case`` (a supervised run, as ``cosim run``), and yields each
``RunResult`` as it ends.  ``LocalPool`` (``local_pool.py``) is the default:
processes on this machine.  Another backend (Dask) implements the same
``Backend`` protocol; ``/work/notes/executor_contract.md`` and the README say
what it must keep.

``run_cases`` gives the outcomes in the jobs' order, whatever order they ended
in, so a study's table is the same whatever the number of workers.  A case
that failed is an outcome like any other (partial, with its reason); only a
signal (SIGINT, SIGTERM, SIGHUP, noted by ``StopSignals``) stops the study:
no further case starts, the running ones stop at their next step boundary
and are partial, and the jobs never started have no outcome.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Iterator, Protocol, Sequence

from cosim.errors import CosimError

if TYPE_CHECKING:                  # annotations only: the CLI builds its help from this module without pandas
    from cosim.processes.case_job import CaseJob
    from cosim.processes.stop_signals import StopSignals
    from cosim.runs.run_result import RunResult

#: the worker processes of a Dask LocalCluster (``--dask local``) without ``--workers``
DASK_LOCAL_WORKERS = 2


@dataclass(frozen=True)
class CaseEvent:
    """What a backend reports while a study runs (for the progress bar)."""

    #: "started" (a process took the job), "progress" (``time``: the simulated time it reached) or "finished"
    kind: str
    key: str
    time: float | None = None
    outcome: RunResult | None = None


Report = Callable[[CaseEvent], None]


class Backend(Protocol):
    """Runs jobs in processes of their own; ``LocalPool`` here, a Dask backend beside it."""

    #: at most this many cases run at once
    workers: int

    def describe(self) -> str:
        """One line for the user: where the cases run (``2 local worker processes``)."""

    def run(self, jobs: Sequence[CaseJob], stops: StopSignals, report: Report) -> Iterator[RunResult]:
        """Run the jobs (at most ``workers`` at once, in the given order of starting), yielding each outcome as it
        ends, once per job started.  Reports "started" and "progress" events (``report`` is called in the calling
        thread).  Once ``stops.received`` is set: start no further job, pass the signal on to the running ones
        (they stop at their next step boundary, partial, or ``NOT_RUN`` before their first step), yield their
        outcomes and return."""


def default_workers() -> int:
    """The cores this process may run on (its affinity, not the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                       # not Linux
        return max(1, os.cpu_count() or 1)


def check_workers(workers: int) -> int:
    """``workers`` if a study may start that many processes at once: at least 1, at most ``workers_per_core``
    (``input_limits``) times the cores this process may use."""
    from cosim.input_limits import current, raise_hint

    if workers < 1:
        raise CosimError(f"--workers {workers}: expected a whole number >= 1 (the cases run at once)")
    per_core, cores = current().workers_per_core, default_workers()
    if workers > per_core * cores:
        raise CosimError(f"--workers {workers}: at most {per_core * cores} processes run at once ({per_core} per "
                         f"core this process may use, {cores} here; workers_per_core; {raise_hint('workers_per_core')})")
    return workers


def run_cases(jobs: Sequence[CaseJob], backend: Backend, stops: StopSignals, report: Report = lambda _: None,
              reuse: Callable[[CaseJob], RunResult | None] = lambda _: None) -> list[RunResult]:
    """Every job's outcome, in the jobs' order: taken from ``reuse`` (an earlier run's, see ``runs.earlier_run``) when it gives
    one, else run on ``backend``.  Jobs that never started (a signal came first) have none."""
    keys = [job.key for job in jobs]
    if len(set(keys)) < len(keys):
        raise CosimError(f"cases with the same name: {sorted({k for k in keys if keys.count(k) > 1})}")
    outcomes: dict[str, RunResult] = {}
    to_run = []
    for job in jobs:
        earlier = reuse(job)
        if earlier is None:
            to_run.append(job)
        else:
            outcomes[job.key] = earlier
            report(CaseEvent("finished", job.key, outcome=earlier))
    if to_run and stops.received is None:
        for outcome in backend.run(to_run, stops, report):
            outcomes[outcome.key] = outcome
            report(CaseEvent("finished", outcome.key, outcome=outcome))
    return [outcomes[k] for k in keys if k in outcomes]
