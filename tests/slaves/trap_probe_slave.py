"""A test-only slave that exercises each pythonfmu trap on demand (parameter ``mode``).

mode 1: raise inside do_step, through support.guarded_step (must become fmi2Discard)
mode 2: raise inside do_step without the guard (pythonfmu turns it into fmi2Fatal)
mode 3: log a message with % through support.log (must arrive as written)
mode 4: log the same message through the raw Fmi2Slave.log (printf garbles it)
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status
from trap_probe_slave_lib import support

MESSAGE = "progress 100% done, ratio 5%d %%"


class TrapProbe(Fmi2Slave):
    output_dependencies = {"y": []}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mode = 0
        self.y = 0.0
        self.register_variable(Integer("mode", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def _advance(self, t, h):
        raise RuntimeError("probe failure at 100%")

    def do_step(self, current_time, step_size):
        if self.mode == 1:
            return support.guarded_step(self, self._advance, current_time, step_size)
        if self.mode == 2:
            self._advance(current_time, step_size)
        if self.mode == 3:
            support.log(self, MESSAGE, Fmi2Status.warning)
        if self.mode == 4:
            self.log(MESSAGE, Fmi2Status.warning)
        self.y += step_size
        return True

    def to_xml(self, model_options=dict()):
        return support.complete_model_structure(super().to_xml(model_options), self.output_dependencies)
