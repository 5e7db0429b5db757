"""The built FMUs on their own: validity, closed forms, state handling, independence."""
from __future__ import annotations

import hashlib
import math
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from cosim.errors import FmuError
from cosim.fmu_build import FMU_SOURCES, build_fmu
from cosim.master.fmi.instance import FmuArchive, FmuInstance
from cosim.models import stage


def test_fmpy_validate_finds_no_problem(fmu_dir):
    for fmu in sorted(fmu_dir.glob("*.fmu")):
        assert validate_fmu(str(fmu)) == [], fmu.name


def test_model_descriptions_declare_what_the_master_relies_on(stage_fmu, controller_fmu):
    for fmu in (stage_fmu, controller_fmu):
        md = read_model_description(str(fmu))
        assert md.fmiVersion == "2.0"
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        assert md.initialUnknowns, fmu.name
    kinds = {v.name: (v.causality, v.variability, v.initial)
             for v in read_model_description(str(controller_fmu)).modelVariables}
    # start values are parameters (every host sets those; libcosim sets no local); theta is the state, read only
    assert all(kinds[f"theta_start[{i}]"] == ("parameter", "fixed", "exact") for i in range(1, 37))
    assert all(kinds[f"theta[{i}]"] == ("local", "continuous", "calculated") for i in range(1, 37))
    stage_md = read_model_description(str(stage_fmu))
    assert all(u.dependencies == [] for u in stage_md.outputs)  # positions/velocities are states
    ctrl_md = read_model_description(str(controller_fmu))
    assert sorted(v.name for v in ctrl_md.outputs[0].dependencies) == [
        "position", "reference_position", "reference_velocity", "velocity"]


def test_without_a_c_compiler_the_build_says_what_it_needs(tmp_path, monkeypatch):
    from cosim import fmu_guard

    monkeypatch.setattr(fmu_guard, "compiler", lambda: None)
    with pytest.raises(FmuError, match=r"building the FMUs needs a C compiler \(cc or gcc\) for their guard layer, "
                                       r"fmus/fmi2_guard.c: install one \(Debian: apt install gcc\)"):
        build_fmu(FMU_SOURCES[3], tmp_path)
    assert not list(tmp_path.glob("*.fmu"))


def test_the_guard_compiles_without_a_warning(fmu_dir, tmp_path):
    import subprocess

    import fmpy

    from cosim.fmu_guard import GUARD_SOURCE, compiler, guard_header

    if compiler() is None:
        pytest.skip("no C compiler")
    from xml.etree import ElementTree

    with zipfile.ZipFile(fmu_dir / "XYStage.fmu") as archive:
        (tmp_path / "guard_model.h").write_text(guard_header(ElementTree.fromstring(archive.read(
            "modelDescription.xml")), "XYStage"))
    done = subprocess.run([compiler(), "-std=gnu11", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
                           "-Wno-unused-parameter", "-I", str(tmp_path), "-I",
                           str(Path(fmpy.__file__).parent / "c-code"), str(GUARD_SOURCE), "-o",
                           str(tmp_path / "guard.so"), "-ldl", "-lpthread", "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_the_linux64_binary_is_the_guard_and_pythonfmu_s_runtime_lies_beside_it(fmu_dir):
    for source in FMU_SOURCES:
        with zipfile.ZipFile(fmu_dir / f"{source.model_name}.fmu") as archive:
            names = set(archive.namelist())
            guard = archive.read(f"binaries/linux64/{source.model_name}.so")
        assert f"binaries/linux64/{source.model_name}_pythonfmu.so" in names
        assert b"the communication point t = %.17g s does not follow on" in guard     # the guard's own words


def test_build_is_reproducible(tmp_path, fmu_dir):
    for source in FMU_SOURCES:
        again = build_fmu(source, tmp_path)
        first = fmu_dir / again.name
        assert hashlib.sha256(again.read_bytes()).digest() == hashlib.sha256(first.read_bytes()).digest()


def test_every_bundled_module_name_is_unique_to_its_fmu(fmu_dir):
    """pythonfmu #228: FMUs share sys.modules, so no two FMUs may bring a module of the same name."""
    seen: dict[str, str] = {}
    for fmu in sorted(fmu_dir.glob("*.fmu")):
        with zipfile.ZipFile(fmu) as z:
            tops = {Path(n).parts[1].removesuffix(".py") for n in z.namelist()
                    if n.startswith("resources/") and n.endswith(".py")}
        tops.discard("pythonfmu")  # pythonfmu's own runtime: the same file in every FMU of one version
        for name in tops:
            assert name not in seen, f"{name} is in both {seen.get(name)} and {fmu.name}"
            seen[name] = fmu.name
    assert {"xystage_slave", "xystage_slave_lib", "afc_slave", "afc_slave_lib"} <= set(seen)


def _stage_start(**overrides) -> dict:
    values = {"x.position_start": 0.2, "x.velocity_start": 0.5, "y.position_start": -0.1, "y.velocity_start": 0.0}
    values.update(overrides)
    return values


def test_stage_matches_the_closed_form_without_friction(stage_fmu):
    """Friction off, constant i_q and T_L: a first-order velocity response and its integral."""
    no_friction = {f"{a}.{n}": 0.0 for a in "xy" for n in ("Fc", "Fs", "Kv")}
    inputs = np.array([(0.0, 1.5, 0.4, -0.5, 0.2)],
                      dtype=[("time", float), ("x.i_q", float), ("x.T_L", float), ("y.i_q", float), ("y.T_L", float)])
    result = simulate_fmu(str(stage_fmu), stop_time=0.2, output_interval=1e-3, step_size=1e-3,
                          start_values={**no_friction, **_stage_start()}, input=inputs,
                          output=["x.position", "x.velocity", "y.position", "y.velocity"])
    t = result["time"]
    for axis, p, i_q, load, x0, v0 in (("x", stage.X_AXIS, 1.5, 0.4, 0.2, 0.5), ("y", stage.Y_AXIS, -0.5, 0.2, -0.1, 0.0)):
        v_inf = (p.Kt * i_q - load) / p.B
        tau = p.J / p.B
        v = v_inf + (v0 - v_inf) * np.exp(-t / tau)
        x = x0 + v_inf * t + (v0 - v_inf) * tau * (1 - np.exp(-t / tau))
        assert result[f"{axis}.velocity"] == pytest.approx(v, rel=1e-8, abs=1e-9)
        assert result[f"{axis}.position"] == pytest.approx(x, rel=1e-8, abs=1e-9)


def test_stage_with_friction_matches_an_independent_solver(stage_fmu):
    """Stribeck friction on, velocity kept positive: against scipy's DOP853 at tight tolerance."""
    p = stage.X_AXIS
    i_q, load = 0.5, 0.1
    result = simulate_fmu(str(stage_fmu), stop_time=0.3, output_interval=1e-2, step_size=1e-2,
                          start_values=_stage_start(), output=["x.position", "x.velocity"],
                          input=np.array([(0.0, i_q, load, 0.0, 0.0)],
                                         dtype=[("time", float), ("x.i_q", float), ("x.T_L", float),
                                                ("y.i_q", float), ("y.T_L", float)]))
    ref = solve_ivp(lambda t, y: stage.derivative(y, i_q, load, p), (0, 0.3), [0.2, 0.5], method="DOP853",
                    rtol=1e-12, atol=1e-12, t_eval=result["time"])
    assert np.all(ref.y[1] > 0)
    assert result["x.position"] == pytest.approx(ref.y[0], rel=1e-9)
    assert result["x.velocity"] == pytest.approx(ref.y[1], rel=1e-9)


def test_controller_runs_standalone_in_simulate_fmu(controller_fmu):
    table = np.array([(0.0, 1.0, 0.0, 0.5, 0.0)], dtype=[("time", float), ("reference_position", float),
                      ("reference_velocity", float), ("position", float), ("velocity", float)])
    result = simulate_fmu(str(controller_fmu), stop_time=0.01, step_size=1e-3, output_interval=1e-3,
                          input=table, output=["i_q", "theta[1]"])
    # constant inputs: theta grows linearly, so does u = theta^T xi; u(t) = t r (e^T p_n) xi^T xi
    from cosim.models import fuzzy
    xi = np.array(fuzzy.basis(0.5, 0.0))
    expected = result["time"] * 50 * (0.5 * 2.5) * float(xi @ xi)
    assert result["i_q"] == pytest.approx(expected, rel=1e-12, abs=1e-15)


@pytest.fixture
def open_instance(tmp_path):
    opened: list[FmuInstance] = []

    def _open(fmu: Path, name: str, parameters: dict | None = None) -> FmuInstance:
        instance = FmuInstance(name, FmuArchive.open(fmu, tmp_path))
        instance.instantiate()
        instance.set_values(parameters or {})
        instance.setup(0.0, None)
        instance.enter_initialization_mode()
        instance.exit_initialization_mode()
        opened.append(instance)
        return instance

    yield _open
    for instance in opened:
        instance.close()


def _controller_inputs(instance: FmuInstance, values=(1.0, 0.5, 0.2, -0.1)) -> None:
    instance.set_values(dict(zip(("reference_position", "reference_velocity", "position", "velocity"), values)))


THETA = [f"theta[{i}]" for i in range(1, 37)]


def test_a_step_s_calls_are_each_counted_and_the_slowest_named_with_when(controller_fmu, open_instance):
    """A step's SetReal, DoStep and GetReal (the ports and ``do_step``) are each timed and counted
    (``CallStatistics.add``); the slowest call is told apart, and a failing call is counted with the ones before
    it."""
    ctrl = open_instance(controller_fmu, "c")
    delays: dict[tuple[str, float], float] = {("fmi2GetReal", 2e-3): 0.05, ("fmi2SetReal", 4e-3): 0.1,
                                               ("fmi2DoStep", 5e-3): 0.06}
    now = {"t": 0.0}
    functions = dict(ctrl._functions)

    def delayed(name):
        real = functions[name]

        def call(*args):
            time.sleep(delays.get((name, now["t"]), 0.0))
            return 3 if (name, now["t"]) == ("fmi2DoStep", 7e-3) else real(*args)
        return call

    ctrl._functions = {**functions, **{name: delayed(name) for name in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")}}
    ctrl._callers.clear()                               # made again, with the delayed functions
    ctrl._step = ctrl.caller("fmi2DoStep")
    inputs, outputs = ctrl.port(["reference_position", "reference_velocity", "position", "velocity"]), ctrl.port(["i_q"])

    def exchange(at: float, step: float) -> None:
        inputs.flush()
        ctrl.do_step(at, step)
        outputs.read()

    statistics = ctrl.statistics
    calls, total = statistics.calls, statistics.total
    for k in range(3):
        now["t"] = k * 1e-3
        exchange(now["t"], 1e-3)
    assert statistics.calls == calls + 9
    assert (statistics.slowest_function, statistics.slowest_time) == ("fmi2GetReal", 2e-3)
    assert 0.05 <= statistics.slowest < 0.09 and statistics.slowest <= statistics.total - total < statistics.slowest + 0.03
    for k in range(3, 7):
        now["t"] = k * 1e-3
        exchange(now["t"], 1e-3)
    # a SetReal is announced with the previous step's time (the heartbeat's)
    assert (statistics.slowest_function, statistics.slowest_time) == ("fmi2SetReal", 3e-3)
    assert 0.1 <= statistics.slowest < 0.14 and statistics.calls == calls + 21
    assert 0.21 <= statistics.total - total < 0.27
    now["t"] = 7e-3
    with pytest.raises(FmuError, match="fmi2DoStep failed with status 3"):
        exchange(now["t"], 1e-3)
    assert statistics.calls == calls + 23                    # the SetReal and the failed DoStep


@pytest.mark.parametrize("serialize", [False, True])
def test_state_save_and_restore_replays_exactly(controller_fmu, stage_fmu, open_instance, serialize):
    ctrl = open_instance(controller_fmu, "c")
    plant = open_instance(stage_fmu, "s", {"x.i_q": 2.0, "y.T_L": 1.0})
    _controller_inputs(ctrl)
    for k in range(3):
        ctrl.do_step(k * 1e-3, 1e-3)
        plant.do_step(k * 1e-3, 1e-3)
    saved = [ctrl.get_state(), plant.get_state()]
    if serialize:
        saved = [i.slave.deSerializeFMUstate(i.slave.serializeFMUstate(s)) for i, s in zip((ctrl, plant), saved)]

    def trajectory():
        out = []
        for k in range(3, 8):
            ctrl.do_step(k * 1e-3, 1e-3)
            plant.do_step(k * 1e-3, 1e-3)
            out.append([ctrl.get_value(n) for n in THETA + ["i_q"]] +
                       [plant.get_value(n) for n in ("x.position", "x.velocity", "y.position")])
        return out

    first = trajectory()
    ctrl.set_state(saved[0])
    plant.set_state(saved[1])
    assert trajectory() == first       # bit for bit
    assert first[0] != first[-1]
    for instance, state in zip((ctrl, plant), saved):
        instance.free_state(state)


def test_two_controller_instances_stay_independent(controller_fmu, open_instance):
    a = open_instance(controller_fmu, "controller_x", {"r": 50.0})
    b = open_instance(controller_fmu, "controller_y", {"r": 20.0, "k1": 10.0, "k2": 1.0})
    _controller_inputs(a)
    _controller_inputs(b, (0.0, 0.0, 0.0, 0.0))
    for k in range(5):
        a.do_step(k * 1e-3, 1e-3)
        b.do_step(k * 1e-3, 1e-3)
    assert [b.get_value(n) for n in THETA] == [0.0] * 36      # zero error: no adaptation in b
    assert (a.get_value("r"), b.get_value("r"), b.get_value("k1")) == (50.0, 20.0, 10.0)
    _controller_inputs(b)
    a2 = [a.get_value(n) for n in THETA]
    for k in range(5, 10):                                   # on from where b's steps got (FMI 2.0)
        b.do_step(k * 1e-3, 1e-3)
    thetas_b = np.array([b.get_value(n) for n in THETA])
    assert [a.get_value(n) for n in THETA] == a2              # stepping b leaves a alone
    # same error, different r and p_n: theta_b = 5 h r_b (e^T p_n,b) xi; theta_a uses r_a, p_n,a
    e = np.array([0.8, 0.6])
    ratio = (20.0 * e @ [25.0, 5.0]) / (50.0 * e @ [2.5, 27.5])
    assert thetas_b == pytest.approx(np.array(a2) * ratio, rel=1e-12)


def test_a_slave_exception_becomes_a_clean_error(stage_fmu, open_instance):
    plant = open_instance(stage_fmu, "s", {"x.i_q": math.nan})
    with pytest.raises(FmuError) as info:
        plant.do_step(0.0, 1e-3)
    text = str(info.value)
    assert "discard" in text and "FloatingPointError" in text and "non-finite" in text
    plant.close()   # terminate and free after the failure: no crash, no dangling instance


def test_invalid_parameter_fails_initialization_with_the_reason_and_the_instance_is_left_alone(controller_fmu,
                                                                                                 tmp_path):
    """pythonfmu fails fmi2ExitInitializationMode only on an exception, as fmi2Fatal, and releases the slave; the
    FMU's guard layer reports fmi2Error: the master shows the FMU's reason without pythonfmu's header line, then
    the guard's, and frees the instance without terminating it (FMI 2.0: after fmi2Error, free or reset)."""
    instance = FmuInstance("c", FmuArchive.open(controller_fmu, tmp_path))
    instance.instantiate()
    instance.set_values({"k1": -1.0})
    instance.setup(0.0, None)
    instance.enter_initialization_mode()
    with pytest.raises(FmuError) as info:
        instance.exit_initialization_mode()
    assert str(info.value) == ("instance 'c' reported errors during initialization:\n"
                               "  c: invalid parameter: k1 must be a finite number > 0 "
                               "(A must be Hurwitz, r positive), got -1.0")
    assert instance.errored and not instance.fatal
    assert any(label == "error" and text.startswith("Fatal py exception") for label, _, text in instance.messages)
    assert instance.messages[-1][:2] == ("warning", "logStatusWarning") and \
        "the FMU's runtime released this instance" in instance.messages[-1][2]
    called = []
    instance.slave.terminate = lambda: called.append("fmi2Terminate")
    free = instance.slave.freeInstance
    instance.slave.freeInstance = lambda: (called.append("fmi2FreeInstance"), free())
    instance.close()
    assert called == ["fmi2FreeInstance"]


def test_unknown_variable_names_close_matches(controller_fmu, tmp_path):
    archive = FmuArchive.open(controller_fmu, tmp_path)
    with pytest.raises(FmuError, match="did you mean reference_position"):
        archive.variable("reference_postion", "controller_x")


def test_build_refuses_a_non_real_variable_without_variability():
    from xml.etree import ElementTree

    from cosim.fmu_build import _check_variabilities

    root = ElementTree.fromstring('<fmiModelDescription><ModelVariables><ScalarVariable name="n" valueReference="0" '
                                  'causality="parameter"><Integer start="1"/></ScalarVariable></ModelVariables>'
                                  '</fmiModelDescription>')
    with pytest.raises(FmuError, match="'n' of type Integer needs an explicit variability"):
        _check_variabilities(root, "Probe.fmu")


def test_the_loader_extracts_each_fmu_once_and_removes_its_folder_when_closed(stage_fmu, controller_fmu):
    from cosim.master.fmi.fmu_loader import FmuLoader
    from cosim.master.system_spec import InstanceSpec

    loader = FmuLoader()
    x, y = (loader.open(InstanceSpec(name, controller_fmu)) for name in ("controller_x", "controller_y"))
    stage_instance = loader.open(InstanceSpec("stage", stage_fmu))
    assert x.archive is y.archive and stage_instance.archive is not x.archive
    workdir = x.archive.unzip_dir.parent
    assert sorted(p.name.split("_")[0] for p in workdir.iterdir()) == ["AdaptiveFuzzyController", "XYStage"]
    loader.close()
    assert not workdir.exists()


def test_an_instance_keeps_only_its_newest_messages_but_counts_every_error(controller_fmu, tmp_path):
    """An FMU that logs at every step must not grow the master's memory: fmu.log has them all."""
    from cosim.master.fmi.instance import KEPT_MESSAGES

    instance = FmuInstance("c", FmuArchive.open(controller_fmu, tmp_path))
    for k in range(3 * KEPT_MESSAGES):
        instance._log(3 if k % 2 else 0, b"logStatusError", f"message {k}".encode())
    assert len(instance.messages) == KEPT_MESSAGES and instance._errors_logged.value == 3 * KEPT_MESSAGES // 2
    assert instance.messages[-1] == ("error", "logStatusError", f"message {3 * KEPT_MESSAGES - 1}")
