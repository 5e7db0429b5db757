"""FMI 2.0 co-simulation of an X-Y linear stage under adaptive fuzzy control.

The public API, imported on first use (``import cosim`` stays cheap, and a
program that needs only the master does not load the studies' plotting)::

    from cosim import Execution, GaussSeidel, LastValueObserver, build_system, load_scenario
"""
from __future__ import annotations

import importlib

#: public name -> the module that defines it
_EXPORTS = {
    # the master
    "Execution": "cosim.master.execution",
    "Snapshot": "cosim.master.execution",
    "SystemSpec": "cosim.master.system_spec",
    "InstanceSpec": "cosim.master.system_spec",
    "Connection": "cosim.master.system_spec",
    "Source": "cosim.master.system_spec",
    "VariableRef": "cosim.master.system_spec",
    "Jacobi": "cosim.master.algorithms.fixed_step",
    "GaussSeidel": "cosim.master.algorithms.fixed_step",
    "make_algorithm": "cosim.master.algorithms.fixed_step",
    "StepControl": "cosim.master.algorithms.error_control",
    "StepLog": "cosim.master.algorithms.error_control",
    "ErrorControlled": "cosim.master.algorithms.error_control",
    "check_rollback": "cosim.master.algorithms.error_control",
    "Stepping": "cosim.master.stepping",
    "plan_stepping": "cosim.master.stepping",
    "Manipulator": "cosim.master.manipulators",
    "PinnedInputs": "cosim.master.manipulators",
    "Observer": "cosim.master.observers",
    "RecordingObserver": "cosim.master.observers",
    "CsvStreamObserver": "cosim.master.observers",
    "LastValueObserver": "cosim.master.observers",
    "check_parameters": "cosim.master.parameters",
    "Instance": "cosim.master.instances",
    "InstanceFactory": "cosim.master.instances",
    "FmuLoader": "cosim.master.fmi.fmu_loader",
    # the scenario language
    "Scenario": "cosim.scenario.settings",
    "XYSetup": "cosim.scenario.xy_setup",
    "load_scenario": "cosim.scenario.scenario_loader",
    "load_cases": "cosim.scenario.sweep_cases",
    "with_overrides": "cosim.scenario.settings",
    # the X-Y system
    "build_system": "cosim.xy.xy_system",
    "eq21": "cosim.xy.metrics",
    "ClosedLoopModel": "cosim.xy.monolithic",
    "SolverSettings": "cosim.xy.monolithic",
    # runs and studies
    "RunResult": "cosim.runs.run_result",
    "RunOptions": "cosim.runs.run_options",
    "simulate": "cosim.runs.cosimulation",
    "simulate_monolithic": "cosim.runs.monolithic_run",
    "write_results": "cosim.runs.run_files",
    "compare": "cosim.studies.compare",
    # errors
    "CosimError": "cosim.errors",
    "ScenarioError": "cosim.errors",
    "FmuError": "cosim.errors",
    "SimulationDiverged": "cosim.errors",
    "RunInterrupted": "cosim.errors",
}

__all__ = ["__version__", *_EXPORTS]


def _version() -> str:
    """The installed version; read on first use: importlib.metadata costs 30 ms, and ``python -m cosim`` guards
    against signals only once this package is imported."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("cosim")
    except PackageNotFoundError:        # a checkout on sys.path that was never installed
        return "0+unknown"


def __getattr__(name: str):
    if name == "__version__":
        globals()[name] = value = _version()
        return value
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'cosim' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
