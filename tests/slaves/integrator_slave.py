"""A test-only slave: ``x' = gain * u``, integrated exactly for the held input.

Two instances make the harmonic oscillator p' = v, v' = -p (gain 1 and -1),
whose solution p = cos t, v = -sin t is the analytic reference for the
master's couplings and input approximations.  Its output ``x`` is a state
(no direct feedthrough).  ``SlaveBase`` saves and restores its state for rollback.
"""
from integrator_slave_lib import support
from pythonfmu import Fmi2Causality, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial


class Integrator(support.SlaveBase):
    output_dependencies = {"x": []}
    state_attributes = ("gain", "x_start", "u", "x", "started")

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
        super().exit_initialization_mode()
        self.started = True

    def _advance(self, current_time, step_size):
        self.x += self.gain * self.u * step_size
