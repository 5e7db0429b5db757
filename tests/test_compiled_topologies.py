"""The compiled step loop beyond the X-Y loop: random systems of FMUs nobody here wrote, against the Python path.

Each system is drawn from a seed: two to six instances of the Reference FMUs (``../shared/fixtures/reference-fmus``:
BouncingBall, Dahlquist, VanDerPol and Feedthrough, native C) and of the faulty test FMU (pythonfmu, ``x' = u``,
failing on cue), wired at random: chains through Feedthrough's direct feedthrough (its order is the dependency
graph's), fan-out (one output to several inputs), cycles through states, sources and noise on connections,
Jacobi or Gauss-Seidel, and now and then an instance on a step of its own (which the compiled loop refuses, with the
reason).  Every system runs twice, with ``COSIM_COMPILED_STEPS=0`` and compiled, and must give the same bits: the
rows, the error and its message (a faulty instance that raises, refuses a step or outputs NaN), the tick reached,
the histories the execution would carry on with (of a run that did not fail), the FMI call counts.  A failure prints the seed and the system; ``COSIM_TEST_SEED``
adds one seed to the fixed ones.
"""
from __future__ import annotations

import os
import random
import shutil
from pathlib import Path

import pytest
from conftest import REFERENCE_FMUS

from cosim.errors import CosimError
from cosim.master.algorithms.fixed_step import make_algorithm
from cosim.master.execution import Execution
from cosim.master.kernel import library
from cosim.master.observers import RecordingObserver
from cosim.master.system_spec import Connection, InstanceSpec, Source, SystemSpec, VariableRef
from cosim.models.signals import Noise, Sinusoid, Step

REFERENCE = REFERENCE_FMUS
pytestmark = [
    pytest.mark.skipif(not REFERENCE.is_dir(), reason=f"needs the Reference FMUs ({REFERENCE})"),
    pytest.mark.skipif(os.environ.get(library.SWITCH) == "0", reason=f"{library.SWITCH}=0 in the environment"),
    pytest.mark.skipif(library.library_path() is None and shutil.which(os.environ.get("CC", "cc")) is None,
                       reason="no C compiler: pip install could not build the compiled step loop"),
]

STEP = 1e-2
DURATION = 1.0
#: each FMU's Real outputs, Real inputs, and whether an output depends on an input within the step
FMUS = {
    "BouncingBall": (("h", "v"), (), False),
    "Dahlquist": (("x",), (), False),
    "VanDerPol": (("x0", "x1"), (), False),
    "Feedthrough": (("Float64_continuous_output", "Float64_discrete_output"),
                    ("Float64_continuous_input", "Float64_discrete_input"), True),
    "Faulty": (("x",), ("u",), False),
}
FAULTS = ("none", "none", "none", "raise", "discard", "nan")
SEEDS = list(range(1, 25)) + ([int(os.environ["COSIM_TEST_SEED"])] if os.environ.get("COSIM_TEST_SEED") else [])


def draw_system(seed: int, faulty_fmu: Path) -> tuple[SystemSpec, str]:
    """A random system and its coupling: instances in order, each input fed by an earlier instance (a
    feedthrough producer: no loop of direct feedthrough), by any instance whose outputs are states (cycles
    allowed), by a source, or left at its start value."""
    rng = random.Random(seed)
    kinds = [rng.choice(list(FMUS)) for _ in range(rng.randint(2, 6))]
    if not any(FMUS[k][1] for k in kinds):
        kinds[rng.randrange(len(kinds))] = rng.choice(("Feedthrough", "Faulty"))
    names = [f"{kind.lower()}{k}" for k, kind in enumerate(kinds)]
    multi_rate = rng.random() < 0.25
    instances, connections, sources = [], [], []
    for k, (name, kind) in enumerate(zip(names, kinds)):
        fmu = faulty_fmu if kind == "Faulty" else REFERENCE / f"{kind}.fmu"
        parameters = {}
        if kind == "Faulty":
            parameters = {"fault": rng.choice(FAULTS), "fault_time": round(rng.uniform(0.2, 0.8), 2)}
        step = 2 * STEP if multi_rate and k == len(names) - 1 else None
        instances.append(InstanceSpec(name, fmu, parameters, step))
        for variable in FMUS[kind][1]:
            target = VariableRef(name, variable)
            producers = [(j, n) for j, n in enumerate(names) if j != k and (j < k or not FMUS[kinds[j]][2])]
            choice = rng.random()
            if producers and choice < 0.65:
                j, producer = rng.choice(producers)
                noise = Noise(std=0.01, sample_time=0.05, seed=seed) if rng.random() < 0.2 else None
                connections.append(Connection(VariableRef(producer, rng.choice(FMUS[kinds[j]][0])), target,
                                              perturbation=noise))
            elif choice < 0.9:
                signal = (Sinusoid(rng.uniform(0.5, 2.0), rng.uniform(1.0, 9.0)) if rng.random() < 0.6
                          else Step(0.3, 0.0, rng.uniform(-1.0, 1.0)))
                sources.append(Source(f"drive.{name}.{variable}", target, signal))
    return SystemSpec(tuple(instances), tuple(connections), tuple(sources)), rng.choice(("jacobi", "gauss-seidel"))


def _kind(instance: InstanceSpec) -> str:
    return Path(instance.fmu).stem


def run(system: SystemSpec, coupling: str) -> dict:
    """The system for ``DURATION`` on the path the environment selects: everything the two paths must share."""
    recorder = RecordingObserver()
    every_output = [VariableRef(i.name, output) for i in system.instances for output in FMUS[_kind(i)][0]]
    execution = Execution(system, STEP, make_algorithm(coupling), stop_time=DURATION, observers=[recorder],
                          record=every_output)            # a consumer's own outputs show what it was fed
    error = None
    with execution:
        try:
            execution.run_until(DURATION)
        except CosimError as exc:
            error = (type(exc).__name__, str(exc))
        histories, tick = None, execution.tick
        if error is None:                  # the FMUs' states are asked for only of a run that did not fail
            state = execution.save()
            histories = state.histories
            execution.free(state)
        stepping, refusal = execution.stepping, execution.compiled_refusal
        calls = {name: instance.statistics.calls for name, instance in execution.instances.items()}
    return {"rows": recorder.to_dataframe(), "error": error, "histories": histories, "tick": tick, "calls": calls,
            "stepping": stepping, "refusal": refusal}


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_a_random_system_steps_compiled_as_in_python_bit_for_bit(seed, faulty_fmu, monkeypatch):
    system, coupling = draw_system(seed, faulty_fmu)
    described = (f"seed {seed} ({coupling}): " + ", ".join(f"{i.name}{'' if i.step is None else f'@{i.step:g}'}"
                                                            f"{i.parameters or ''}" for i in system.instances)
                 + "; " + ", ".join(f"{c.source}->{c.target}" for c in system.connections)
                 + "; " + ", ".join(s.target.__str__() for s in system.sources))
    monkeypatch.setenv(library.SWITCH, "0")
    python = run(system, coupling)
    monkeypatch.delenv(library.SWITCH)
    compiled = run(system, coupling)
    assert python["rows"].equals(compiled["rows"]), described
    assert len(compiled["rows"]) >= 2, described
    for key in ("error", "histories", "tick", "calls"):
        assert python[key] == compiled[key], (key, described)
    if any(i.step is not None for i in system.instances):
        assert compiled["refusal"] == "an instance steps on a step of its own", described
    else:
        assert compiled["stepping"] == "compiled", (compiled["refusal"], described)


def test_the_drawn_systems_cover_what_the_compiled_loop_must_get_right(faulty_fmu):
    """Over the fixed seeds: chains through feedthrough, fan-out, cycles, noise, sources, both couplings, several
    rates, and every fault of the faulty FMU."""
    seen = set()
    for seed in SEEDS:
        system, coupling = draw_system(seed, faulty_fmu)
        seen.add(coupling)
        kinds = {i.name: _kind(i) for i in system.instances}
        produced = [str(c.source) for c in system.connections]
        if any(kinds[c.source.instance] == "Feedthrough" for c in system.connections):
            seen.add("chain through feedthrough")
        if len(produced) != len(set(produced)):
            seen.add("fan-out")
        if any(kinds[c.target.instance] == kinds[c.source.instance] == "Faulty" for c in system.connections):
            seen.add("faulty into faulty")
        position = {i.name: k for k, i in enumerate(system.instances)}
        if any(position[c.source.instance] > position[c.target.instance] for c in system.connections):
            seen.add("a producer after its consumer")
        seen.update({"noise" for c in system.connections if c.perturbation is not None})
        seen.update({"source" for _ in system.sources})
        seen.update({"several rates" for i in system.instances if i.step is not None})
        seen.update({f"fault {i.parameters['fault']}" for i in system.instances if "fault" in i.parameters})
    assert {"jacobi", "gauss-seidel", "chain through feedthrough", "fan-out", "noise", "source", "several rates",
            "a producer after its consumer", "fault raise", "fault discard", "fault nan", "fault none"} <= seen, seen
