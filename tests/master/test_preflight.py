"""master/preflight.py on mock instances: the report of what the instances declare and what applies."""
from pathlib import Path

from cosim.master.algorithms.error_control import StepControl
from cosim.master.preflight import preflight
from cosim.master.system_spec import Connection, InstanceSpec, SystemSpec, VariableRef

from .mock_instance import GAIN, INTEGRATOR, MockFactory, oscillator


def report(system, base=0.01):
    return preflight(system, base, "gauss-seidel", instance_factory=lambda: MockFactory([INTEGRATOR, GAIN]))


def test_the_report_shows_capabilities_dependencies_delays_and_the_algorithms():
    text = report(oscillator(order=1, v_step=0.02))
    assert "p: Integrator.fmu (model Integrator, mock), step 0.01 s" in text
    assert "v: Integrator.fmu (model Integrator, mock), step 0.02 s" in text
    assert "output x depends directly on: no input (a state)" in text
    assert "v.x -> p.u: linear; Jacobi: one step of v (0.02 s); Gauss-Seidel: one step of v (0.02 s)" in text
    assert "p.x -> v.u: linear; Jacobi: one step of p (0.01 s); Gauss-Seidel: none (steps after its producer)" in text
    assert "gauss-seidel: yes, order p, v" in text and "multi-rate: yes, ratios p 1, v 2" in text
    assert "error-controlled steps: no: error-controlled steps need one communication step" in text


def test_an_algebraic_loop_is_reported_and_error_control_is_tried_for_real():
    fmu = Path("Gain.fmu")
    loop = SystemSpec((InstanceSpec("a", fmu), InstanceSpec("b", fmu)),
                      (Connection(VariableRef("a", "y"), VariableRef("b", "u")),
                       Connection(VariableRef("b", "y"), VariableRef("a", "u"))), ())
    text = report(loop)
    assert "gauss-seidel: no: algebraic loop a.y -> b.u -> b.y -> a.u -> a.y" in text
    assert "error-controlled steps: yes (round trip reproduces every output exactly)" in report(oscillator())


def test_under_error_control_the_report_shows_the_configured_step_and_the_tick_apart():
    control = StepControl(rtol=1e-3, atol=1e-3, min_step=0.02, max_step=0.16, initial_step=0.04)
    text = preflight(oscillator(order=1), control.tick, "gauss-seidel", step_control=control,
                     instance_factory=lambda: MockFactory([INTEGRATOR, GAIN]))
    lines = text.splitlines()
    assert "  p: Integrator.fmu (model Integrator, mock), step error-controlled, 0.02 to 0.16 s (first 0.04 s)" in lines
    assert "  v.x -> p.u: linear; Jacobi: one step of v (0.02 to 0.16 s); Gauss-Seidel: one step of v (0.02 to " \
           "0.16 s)" in lines
    assert "  time base: tick 0.01 s (min_step / 2: every step is a whole, even number of ticks)" in lines
    assert "0.01 s" not in text.replace("tick 0.01 s", "")      # the tick is no instance's step
