"""fmus/slave_support.py's SlaveBase: a slave declares its variables and physics, the base does the rest.

pythonfmu 0.7.0 takes the class whose MRO reaches Fmi2Slave deepest as the
model, at build time and when the FMU loads, and skips abstract classes.  This
builds a slave derived from SlaveBase (``tests/slaves/integrator_slave.py``)
and runs it, so a pythonfmu upgrade that finds the model another way fails here.
"""
from __future__ import annotations

import inspect
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO
from fmpy import read_model_description, simulate_fmu

from cosim.fmu_build import FMU_SOURCES, FmuSource, build_fmu, stage_slave
from cosim.master.fmi.archive import FmuArchive
from cosim.master.fmi.instance import FmuInstance

SOURCE = FmuSource("Integrator", "integrator_slave.py", REPO / "tests" / "slaves")


@pytest.fixture(scope="module")
def derived_fmu(tmp_path_factory) -> Path:
    return build_fmu(SOURCE, tmp_path_factory.mktemp("derived"))


def model_class(source: FmuSource, staging: Path, extra: str = ""):
    """pythonfmu's own choice of model class in the staged slave module (``extra`` appended to it)."""
    from pythonfmu.builder import get_model_class

    staging.mkdir()
    script = stage_slave(source, staging)
    if extra:
        script.write_text(script.read_text() + extra)
    sys.path.insert(0, str(staging))
    try:
        return get_model_class(script), sys.modules[f"{script.stem}_lib.support"].SlaveBase
    finally:
        sys.path.remove(str(staging))
        for name in [m for m in sys.modules if m.split(".")[0] in (script.stem, f"{script.stem}_lib")]:
            del sys.modules[name]


@pytest.mark.parametrize("source", [SOURCE, *FMU_SOURCES], ids=lambda s: s.model_name)
def test_pythonfmu_takes_each_slave_s_own_class_as_the_model(tmp_path, source):
    model, base = model_class(source, tmp_path / "src")
    assert model.__name__ == source.model_name and issubclass(model, base) and model is not base


def test_the_abstract_base_is_not_the_model_even_when_the_slave_module_names_it(tmp_path):
    """The slaves reach the base as ``support.SlaveBase``, so it is no member of their module; if one imports
    it by name, pythonfmu still takes the derived class: it is deeper, and abstract classes are skipped."""
    extra = "\nfrom integrator_slave_lib.support import SlaveBase  # noqa: E402,F401\n"
    model, base = model_class(SOURCE, tmp_path / "src", extra)
    assert model.__name__ == "Integrator" and inspect.isabstract(base)


def test_the_base_writes_the_model_structure_and_the_state_capabilities(derived_fmu):
    md = read_model_description(str(derived_fmu))
    assert md.modelName == "Integrator"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    [output] = md.outputs
    assert output.variable.name == "x" and output.dependencies == []           # a state: no feedthrough
    assert [u.variable.name for u in md.initialUnknowns] == ["x"]


def test_the_derived_slave_steps_through_the_base_in_another_host(derived_fmu):
    signal = np.array([(0.0, 2.0), (1.0, 2.0)], dtype=[("time", float), ("u", float)])
    result = simulate_fmu(str(derived_fmu), stop_time=0.5, step_size=0.1, output_interval=0.1, input=signal,
                          start_values={"gain": 3.0, "x_start": 1.0}, output=["x"])
    assert result["x"][-1] == pytest.approx(1.0 + 3.0 * 2.0 * 0.5, rel=1e-12)


def test_the_base_saves_restores_and_serializes_the_whole_state(derived_fmu, tmp_path):
    instance = FmuInstance("i", FmuArchive.open(derived_fmu, tmp_path))
    try:
        _save_restore_serialize(instance)
    finally:
        instance.close()


def _save_restore_serialize(instance: FmuInstance) -> None:
    instance.instantiate()
    instance.set_values({"gain": 2.0, "x_start": 0.5})
    instance.setup(0.0, None)
    instance.enter_initialization_mode()
    instance.exit_initialization_mode()
    u = instance.port(["u"])
    u.values[0] = 1.0
    u.flush()
    instance.do_step(0.0, 0.25)
    state = instance.get_state()
    serialized = instance.slave.serializeFMUstate(state)
    instance.do_step(0.25, 0.25)
    assert instance.get_value("x") == 1.5
    instance.set_state(state)
    assert instance.get_value("x") == 1.0
    instance.do_step(0.25, 0.25)
    instance.set_state(instance.slave.deSerializeFMUstate(serialized))
    assert instance.get_value("x") == 1.0 and instance.get_value("gain") == 2.0
    instance.free_state(state)
