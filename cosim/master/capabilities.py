"""What an FMU declares it can do, and so what the master may not ask of it.

- ``canHandleVariableCommunicationStepSize="false"``: the instance never gets a split step, so a
  source's breakpoint off the step grid acts at the next communication point (``fixed_step_instances``);
  error-controlled steps are refused (``algorithms.error_control.check_rollback``).
- ``canGetAndSetFMUstate="false"``: no rollback, so no error-controlled steps (``check_rollback``).
- ``canBeInstantiatedOnlyOncePerProcess="true"``: a system with two instances of such an FMU is refused
  (``check_once_per_process``); one instance is fine, and a supervised run is a process of its own.
- ``needsExecutionTool``: reported by ``cosim check``, never refused (this project's FMUs declare it:
  they need a Python).
"""
from __future__ import annotations

from typing import Any, Mapping

from cosim.errors import CosimError
from cosim.master.system_spec import SystemSpec


def fixed_step_instances(descriptions: Mapping[str, Any]) -> tuple[str, ...]:
    """The instances whose FMU cannot handle a variable communication step."""
    return tuple(name for name, md in descriptions.items()
                 if not md.coSimulation.canHandleVariableCommunicationStepSize)


def check_once_per_process(system: SystemSpec, descriptions: Mapping[str, Any]) -> None:
    by_fmu: dict[str, list[str]] = {}
    for spec in system.instances:
        if descriptions[spec.name].coSimulation.canBeInstantiatedOnlyOncePerProcess:
            by_fmu.setdefault(str(spec.fmu), []).append(spec.name)
    for fmu, names in by_fmu.items():
        if len(names) > 1:
            raise CosimError(f"{fmu} declares canBeInstantiatedOnlyOncePerProcess, and the system has "
                             f"{len(names)} instances of it ({', '.join(names)}): give each its own FMU file")


def breakpoint_note(fixed: tuple[str, ...]) -> str:
    return (f"sources' breakpoints off the step grid act at the next communication point: "
            f"{', '.join(fixed)} cannot handle a variable communication step")
