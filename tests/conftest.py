"""Shared fixtures: the FMUs are built once per test session from the current sources."""
from __future__ import annotations

import fcntl
import importlib.util
import os
import pickle
import sys
from pathlib import Path
from types import ModuleType

import pytest

from cosim.fmu_build import FMU_SOURCES, build_fmu, fmu_path
from cosim.master.fmi import pythonfmu_exit

# The tests load FMUs through fmpy.simulate_fmu too: protect this process's exit as cosim does its own.
pythonfmu_exit.install()

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"
#: the FMI 2.0 Reference FMUs beside the checkout (``../shared``: CI has them); ``COSIM_REFERENCE_FMUS`` names them
#: for a copy of the tree elsewhere (``tests/mutants.py``)
REFERENCE_FMUS = Path(os.environ.get("COSIM_REFERENCE_FMUS", REPO.parent / "shared" / "fixtures" / "reference-fmus"))


def load_bench(name: str) -> ModuleType:
    """``bench/<name>.py`` (bench/ is no package): loaded from its file with bench/ on the path, as when the
    script runs (its shared helpers are ``bench/common.py``), and registered first, as its dataclasses need."""
    folder = str(REPO / "bench")
    if folder not in sys.path:
        sys.path.append(folder)
    spec = importlib.util.spec_from_file_location(f"bench_{name}", REPO / "bench" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fmus")
    for source in FMU_SOURCES:
        build_fmu(source, out)
    return out


@pytest.fixture(scope="session")
def paper_circle_run(fmu_dir, tmp_path_factory):
    """The whole 10 s paper_circle co-simulation as shipped (about 5 s of CPU), for every test that reads it (none
    changes it): run once per test session.  Under pytest-xdist the first worker to need it runs it and pickles it
    into the folder its session's workers share (their temp folders' parent), the others wait on the lock and
    read it."""
    from cosim.runs.cosimulation import simulate
    from cosim.scenario.scenario_loader import load_scenario

    def run():
        return simulate(load_scenario(SCENARIOS / "paper_circle.yaml"), fmu_dir)

    if "PYTEST_XDIST_WORKER" not in os.environ:           # one process: its session fixture is the sharing
        return run()
    shared = tmp_path_factory.getbasetemp().parent / "paper_circle_run.pickle"
    with open(shared.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not shared.exists():
            shared.write_bytes(pickle.dumps(run()))
        return pickle.loads(shared.read_bytes())


@pytest.fixture(scope="session", autouse=True)
def forkserver_with_every_import():
    """This test process's forkserver, once a study starts it, imports what any case of any study imports.

    A command runs one study, and its forkserver imports what that study's cases need
    (``local_pool.forkserver_preload``).  A test process runs many studies: its forkserver is started once, by its
    first study, so each later case imported what that study did not preload, scipy's integrators above all: about
    0.5 s of CPU for each monolithic case (4 ``compare`` of 0.02 s, 8 monolithic cases and 4 co-simulations: 8.4 s
    of CPU with every import, 12.6 s without), the largest import in `bench/suite_profile.py`'s profile of the suite.
    Started by the first study, not here: a session that runs none (one test file, `make test-fast`'s tests of a
    module) pays nothing.  Which modules a case inherits changes no number; ``test_executor.py`` tests the choice
    itself, with its own ``_context``."""
    from cosim.processes import case_job, local_pool

    every_import = [*local_pool.POOL_IMPORTS, *case_job.STEPPING_IMPORTS, *case_job.DRAWING_IMPORTS,
                    *case_job.SOLVING_IMPORTS]
    start = local_pool._context
    patch = pytest.MonkeyPatch()
    patch.setattr(local_pool, "_context", lambda preload: start(every_import))
    yield
    patch.undo()


@pytest.fixture(scope="session")
def stage_fmu(fmu_dir) -> Path:
    return fmu_path("XYStage", fmu_dir)


@pytest.fixture(scope="session")
def controller_fmu(fmu_dir) -> Path:
    return fmu_path("AdaptiveFuzzyController", fmu_dir)


#: the test files that take longest, longest first (each file's tests added up, `make test` of 2026-12-20 on the
#: 2-core machine).  `make test` gives pytest-xdist one whole file at a time (--dist loadfile) in collection order
#: (--no-loadscope-reorder), so these go first and the short files fill in at the end: by default xdist orders the
#: files by their number of tests, which sent test_signals_any_moment.py (3 tests, a minute) out last, while the
#: other core had run out of work.  Only the order matters: a file missing here runs after these, as collected.
LONGEST_FIRST = ("test_signals_any_moment.py", "test_compare.py", "test_dask_backend.py", "test_results_folder.py",
                 "test_executor.py", "test_bounded_memory.py", "test_supervised_run.py", "test_results_unchanged.py",
                 "test_cosim_run.py", "test_master_fmus.py", "test_monolithic.py", "test_bench_floor.py",
                 "test_pythonfmu_traps.py", "test_report.py", "test_metrics.py", "test_controllers.py",
                 "test_rerun.py", "test_limits.py", "test_start_up.py", "test_other_tools.py")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Run the files of LONGEST_FIRST first, in its order; every file's tests stay together and in their order."""
    rank = {REPO / "tests" / name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path, len(rank)))            # a stable sort


#: a test that takes longer than this (call, set-up and tear-down) belongs in `make test` only: mark it slow
SLOW_SECONDS = 2.0
_elapsed: dict[str, float] = {}
_unmarked: set[str] = set()


def pytest_runtest_logreport(report):
    """Add up each test's phases from its reports: under pytest-xdist the reports reach the controller, which
    prints the summary, while the tests run in the workers."""
    _elapsed[report.nodeid] = _elapsed.get(report.nodeid, 0.0) + report.duration
    if "slow" not in report.keywords:
        _unmarked.add(report.nodeid)


def pytest_terminal_summary(terminalreporter):
    """Name the tests that took over SLOW_SECONDS without the slow mark, so the fast loop stays fast."""
    unmarked_slow = sorted(((n, t) for n, t in _elapsed.items() if t > SLOW_SECONDS and n in _unmarked),
                           key=lambda item: -item[1])
    if unmarked_slow:
        terminalreporter.section("tests over 2 s without @pytest.mark.slow")
        for nodeid, elapsed in unmarked_slow:
            terminalreporter.line(f"{elapsed:6.2f} s  {nodeid}")


@pytest.fixture(scope="session")
def faulty_fmu(tmp_path_factory) -> Path:
    """``tests/slaves/faulty_slave.py``: fails on cue (its ``fault`` parameter), for the supervised worker's tests."""
    from cosim.fmu_build import FmuSource

    return build_fmu(FmuSource("Faulty", "faulty_slave.py", REPO / "tests" / "slaves"), tmp_path_factory.mktemp("faulty"))
