"""A test-only slave that fails on cue: ``x' = u`` until ``fault_time``, then the ``fault``.

``fault`` (a String parameter) picks what happens in the first ``do_step``
that starts at or after ``fault_time``:

- ``none``: nothing (the slave integrates to the end);
- ``raise``: an exception escapes ``do_step`` (pythonfmu makes it fmi2Error);
- ``nan``: the output becomes NaN;
- ``discard``: the step is refused (fmi2Discard);
- ``sleep``: the step takes ``fault_seconds`` of wall time, then goes on;
- ``hang``: the step never returns;
- ``exit``: the process ends (``os._exit(7)``);
- ``abort``: the process aborts (SIGABRT);
- ``segfault``: the process reads address 0 (SIGSEGV).

The supervised worker's tests run each of them through ``cosim run``.
"""
import ctypes
import os
import time

from faulty_slave_lib import support
from pythonfmu import Fmi2Causality, Fmi2Variability, Real, String
from pythonfmu.enums import Fmi2Initial

FAULTS = ("none", "raise", "nan", "discard", "sleep", "hang", "exit", "abort", "segfault")


class Faulty(support.SlaveBase):
    output_dependencies = {"x": []}
    state_attributes = ("fault", "fault_time", "fault_seconds", "u", "x")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fault = "none"
        self.fault_time = 0.0
        self.fault_seconds = 1.0
        self.u = 1.0
        self.x = 0.0
        fixed = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(String("fault", **fixed))
        self.register_variable(Real("fault_time", **fixed))
        self.register_variable(Real("fault_seconds", **fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated))

    def _setup(self):
        if self.fault not in FAULTS:
            raise ValueError(f"fault must be one of {', '.join(FAULTS)}, got {self.fault!r}")

    def do_step(self, current_time, step_size):
        if self.fault == "raise" and current_time >= self.fault_time - 1e-12:
            raise RuntimeError(f"the fault 'raise' at t = {current_time:g} s")
        return super().do_step(current_time, step_size)

    def _advance(self, current_time, step_size):
        if current_time >= self.fault_time - 1e-12:
            self._fail()
        self.x += self.u * step_size

    def _fail(self):
        fault, self.fault = self.fault, "none" if self.fault == "sleep" else self.fault
        if fault == "nan":
            self.x = float("nan")
        elif fault == "discard":
            raise ValueError(f"the fault 'discard' at fault_time {self.fault_time:g} s")
        elif fault == "sleep":
            time.sleep(self.fault_seconds)
        elif fault == "hang":
            while True:
                time.sleep(0.01)
        elif fault == "exit":
            os._exit(7)
        elif fault == "abort":
            os.abort()
        elif fault == "segfault":
            ctypes.string_at(0)
