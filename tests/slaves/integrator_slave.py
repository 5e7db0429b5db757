"""A test-only slave: ``x' = gain * u``, integrated exactly for the held input.

Two instances make the harmonic oscillator p' = v, v' = -p (gain 1 and -1),
whose solution p = cos t, v = -sin t is the analytic reference for the
master's couplings and input approximations.  Its output ``x`` is a state
(no direct feedthrough), and it saves and restores its state for rollback.
"""
from integrator_slave_lib import support
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial


class Integrator(Fmi2Slave):
    output_dependencies = {"x": []}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.gain = 1.0
        self.x_start = 0.0
        self.u = 0.0
        self.x = 0.0
        self.started = False
        self.register_variable(Real("gain", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("x_start", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                    setter=self._set_start, getter=lambda: self.x_start))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated))

    def _set_start(self, value):
        self.x_start = float(value)
        if not self.started:
            self.x = self.x_start

    def exit_initialization_mode(self):
        self.started = True

    def _advance(self, current_time, step_size):
        self.x += self.gain * self.u * step_size

    def do_step(self, current_time, step_size):
        return support.guarded_step(self, self._advance, current_time, step_size)

    def to_xml(self, model_options=dict()):
        return support.complete_model_structure(super().to_xml(model_options), self.output_dependencies)

    def _get_fmu_state(self):
        return support.capture_state({"gain": self.gain, "x_start": self.x_start, "u": self.u, "x": self.x,
                                      "started": self.started})

    def _set_fmu_state(self, state):
        support.restore_state(self, state)

    _fmu_state_to_bytes = staticmethod(support.state_to_bytes)
    _fmu_state_from_bytes = staticmethod(support.state_from_bytes)
