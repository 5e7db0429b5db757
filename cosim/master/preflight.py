"""The preflight report: what a system's FMUs declare and what each coupling will do with them.

Printed by ``cosim check`` before anything runs: per instance its FMU, its
step and the capabilities its modelDescription declares, with each output's
direct dependencies; per connection the approximation and the delay each
coupling introduces; and which stepping algorithms the system supports.  The
error-controlled mode is tried for real: the FMUs are instantiated and a
save/step/restore/step round trip must reproduce the outputs exactly.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

from cosim.errors import CosimError
from cosim.master.algorithms.dependencies import declared_dependencies, find_algebraic_loop
from cosim.master.algorithms.error_control import StepControl, check_rollback
from cosim.master.algorithms.fixed_step import GaussSeidel, Jacobi
from cosim.master.capabilities import fixed_step_instances
from cosim.master.execution import Execution
from cosim.master.fmi.fmu_loader import FmuLoader
from cosim.master.history import APPROXIMATIONS
from cosim.master.instances import InstanceFactory
from cosim.master.system_spec import SystemSpec, VariableRef

CAPABILITIES = ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate", "canSerializeFMUstate",
                "providesDirectionalDerivative", "canInterpolateInputs", "maxOutputDerivativeOrder",
                "canBeInstantiatedOnlyOncePerProcess", "needsExecutionTool")
_APPROXIMATION_NAMES = {order: name for name, order in APPROXIMATIONS.items()}


def _rollback_verdict(execution: Execution) -> str:
    try:
        check_rollback(execution, execution.algorithm)
    except CosimError as exc:
        return f"no: {exc}"
    return "yes (round trip reproduces every output exactly)"


def preflight(system: SystemSpec, base_step: float, coupling: str, order: tuple[str, ...] | None = None,
              record: Sequence[VariableRef] = (), instance_factory: Callable[[], InstanceFactory] = FmuLoader,
              step_control: StepControl | None = None) -> str:
    """The report, from the instances initialized as a run would (names, causality and values checked so);
    a requested Gauss-Seidel order that does not fit the instances is an error, as in a run.  Under
    ``step_control`` (``base_step`` is then its tick) each instance's step is the controlled one, its bounds
    shown, and the tick is a line of its own: the tick is no step an instance takes."""
    with Execution(system, base_step, Jacobi(), record=record, instance_factory=instance_factory()) as execution:
        md = {name: execution.model_description(name) for name in execution.instance_names()}
        dependencies = {name: declared_dependencies(m) for name, m in md.items()}
        loop = find_algebraic_loop(system.connections, dependencies)
        if loop is None:
            gauss_seidel = GaussSeidel(order)
            gauss_seidel.bind(execution)
        rollback = _rollback_verdict(execution)
    return _report(system, base_step, coupling, md, dependencies, loop, None if loop else gauss_seidel.order, rollback,
                   step_control)


def _report(system: SystemSpec, base_step: float, coupling: str, md: dict, dependencies: dict,
            loop: list[str] | None, gs_order: tuple[str, ...] | None, rollback: str,
            step_control: StepControl | None) -> str:
    steps = {spec.name: spec.step or base_step for spec in system.instances}
    shown = {name: step_control.bounds if step_control else f"{h:g} s" for name, h in steps.items()}
    lines = ["instances:"]
    for spec in system.instances:
        m = md[spec.name]
        cs = m.coSimulation
        lines.append(f"  {spec.name}: {Path(spec.fmu).name} (model {m.modelName}, {m.generationTool}), "
                     f"step {step_control.describe() if step_control else shown[spec.name]}")
        lines.append("    " + ", ".join(f"{c} {getattr(cs, c)}" for c in CAPABILITIES))
        for output, inputs in dependencies[spec.name].items():
            lines.append(f"    output {output} depends directly on: {', '.join(inputs) or 'no input (a state)'}")
    lines.append("connections (approximation; delay it adds under each coupling):")
    for c in system.connections:
        producer = c.source.instance
        jacobi = f"one step of {producer} ({shown[producer]})"
        if gs_order is None:
            gauss = "-"
        elif gs_order.index(producer) < gs_order.index(c.target.instance):
            gauss = "none (steps after its producer)"
        else:
            gauss = jacobi
        lines.append(f"  {c.source} -> {c.target}: {_APPROXIMATION_NAMES[c.approximation]}; "
                     f"Jacobi: {jacobi}; Gauss-Seidel: {gauss}")
    for s in system.sources:
        lines.append(f"  source {s.name} -> {s.target}: evaluated at each step's start")
    lines.append("algorithms:")
    lines.append(f"  {Jacobi.name}: yes")
    lines.append(f"  {GaussSeidel.name}: " + (f"no: algebraic loop {' -> '.join(loop)}" if loop
                                             else f"yes, order {', '.join(gs_order)}"))
    ratios = {n: round(h / base_step) for n, h in steps.items()}
    lines.append(f"  multi-rate: {'yes, ratios ' + ', '.join(f'{n} {r}' for n, r in ratios.items()) if len(set(ratios.values())) > 1 else 'not used (one step for all)'}")
    lines.append(f"  error-controlled steps: {rollback}")
    if step_control:
        lines.append(f"  time base: tick {step_control.describe_tick()}")
    fixed = fixed_step_instances(md)
    lines.append("  sources' breakpoints between communication points: " + (
        "act at the next communication point (error-controlled steps choose their own points)" if step_control
        else f"act at the next communication point ({', '.join(fixed)} cannot handle a variable communication "
             f"step)" if fixed else "split the step there (event-exact)"))
    lines.append(f"chosen: {coupling}")
    return "\n".join(lines)
