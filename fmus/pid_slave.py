"""FMU slave: a PID position controller for one axis (``cosim.models.pid``), interchangeable with
AdaptiveFuzzyController: the same inputs (reference position and velocity, measured position and
velocity) and the same output ``i_q`` (direct feedthrough).  Over a communication step the inputs are
held, so the integral of the position error advances exactly by ``h e``.
"""
from __future__ import annotations

import math

from pid_slave_lib import support
from pid_slave_lib.models import adaptive_fuzzy, pid
from pythonfmu import Fmi2Causality, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

INPUTS = ("reference_position", "reference_velocity", "position", "velocity")
GAINS = {"kp": "proportional gain", "ki": "integral gain", "kd": "derivative gain"}


class PidController(support.SlaveBase):
    author = "cosim project"
    description = "PID position controller, one axis (the baseline for the adaptive fuzzy controller)"

    output_dependencies = {"i_q": list(INPUTS)}
    initial_dependencies = {"i_q": [*INPUTS, *GAINS, "integral"]}
    variable_units = pid.VARIABLE_UNITS
    state_attributes = ("values",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = pid.PidParameters()
        self.values = {name: 0.0 for name in INPUTS}
        self.values.update({name: getattr(defaults, name) for name in GAINS})
        self.values["integral"] = 0.0
        self.params: pid.PidParameters | None = None
        for name in INPUTS:
            self._register(name, Fmi2Causality.input, None, name.replace("_", " "))
        for name, text in GAINS.items():
            self._register(name, Fmi2Causality.parameter, Fmi2Variability.tunable, text)
        self.register_stored(Real("integral", causality=Fmi2Causality.local, variability=Fmi2Variability.continuous,
                                  initial=Fmi2Initial.exact, description="integral of the position error"))
        self.register_variable(Real("i_q", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                                    description="current command", getter=self._control))

    def _register(self, name, causality, variability, description):
        """An input is stored plainly; a gain drops the parameters built from it."""
        def setter(value, name=name):
            self.values[name] = float(value)
            self.params = None
        self.register_stored(Real(name, causality=causality, variability=variability, description=description),
                             setter=setter if name in GAINS else None)

    def _gains(self) -> pid.PidParameters:
        if self.params is None:
            self.params = pid.PidParameters(**{name: self.values[name] for name in GAINS})
        return self.params

    def _error(self) -> tuple[float, float]:
        v = self.values
        return adaptive_fuzzy.tracking_error((v["reference_position"], v["reference_velocity"]),
                                             (v["position"], v["velocity"]))

    def _control(self) -> float:
        try:
            return pid.command(self._gains(), self._error(), self.values["integral"])
        except ValueError as exc:
            support.log(self, f"{self.instance_name}: cannot compute i_q: {exc}", Fmi2Status.error)
            return math.nan

    def _setup(self) -> None:
        self._gains()

    def _advance(self, current_time: float, step_size: float) -> None:
        self._gains()
        self.values["integral"] += step_size * pid.integral_rate(self._error())
        if not math.isfinite(self.values["integral"]):
            raise FloatingPointError(f"the integral became non-finite at t={current_time + step_size!r}")

    def _restored(self) -> None:
        self.params = None
