"""FMU slave: the scenario's references and disturbances as outputs, for hosts without scenario files.

Four channels: ``x.reference``, ``y.reference`` (outputs ``<axis>.position``
and ``<axis>.velocity``, the signal and its time derivative) and
``x.disturbance``, ``y.disturbance`` (output ``<axis>.disturbance``).  Each
channel is one signal kind (parameter ``<channel>.kind``: 0 constant
``value``; 1 sine ``offset + amplitude sin(angular_frequency t + phase)``,
a cosine being a phase of pi/2; 2 step from ``before`` to ``value`` at
``time``).  The circle contour of section 4 is a cosine on X and a sine on Y.
Outputs hold the values at the FMU's current time: at the start time after
initialization, at ``t + h`` after a step.  The signals are
``trajectory_slave_lib.models.signals``, the classes the master's sources use.
"""
from __future__ import annotations

from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial
from trajectory_slave_lib import support
from trajectory_slave_lib.models import signals

CHANNELS = ("x.reference", "y.reference", "x.disturbance", "y.disturbance")
CONSTANT, SINE, STEP = 0, 1, 2
PARAMETERS = {
    "value": "constant level; the level after a step",
    "before": "a step's level before its time",
    "time": "a step's time [s]",
    "amplitude": "sine amplitude",
    "angular_frequency": "sine angular frequency [rad/s]",
    "phase": "sine phase [rad] (pi/2: a cosine)",
    "offset": "sine offset",
}


def make_signal(kind: int, p: dict) -> signals.Signal:
    if kind == CONSTANT:
        return signals.Constant(p["value"])
    if kind == SINE:
        return signals.Sinusoid(p["amplitude"], p["angular_frequency"], p["phase"], p["offset"])
    if kind == STEP:
        return signals.Step(p["time"], p["before"], p["value"])
    raise ValueError(f"kind must be 0 (constant), 1 (sine) or 2 (step), got {kind!r}")


class TrajectoryGenerator(support.SlaveBase):
    author = "cosim project"
    description = "References (position, velocity) and disturbances of the X-Y stage scenarios"

    output_dependencies = {name: [] for a in ("x", "y") for name in (f"{a}.position", f"{a}.velocity", f"{a}.disturbance")}
    state_attributes = ("time", "values")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.values: dict[str, float] = {}
        self.signals: dict[str, signals.Signal] = {}
        for channel in CHANNELS:
            self.values[f"{channel}.kind"] = CONSTANT
            self.register_variable(Integer(
                f"{channel}.kind", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=f"{channel}: 0 constant, 1 sine, 2 step",
                getter=lambda c=channel: self.values[f"{c}.kind"],
                setter=lambda v, c=channel: self._set(f"{c}.kind", int(v))))
            for name, text in PARAMETERS.items():
                key = f"{channel}.{name}"
                self.values[key] = 0.0
                self.register_variable(Real(
                    key, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                    description=f"{channel}: {text}", getter=lambda k=key: self.values[k],
                    setter=lambda v, k=key: self._set(k, float(v))), nested=False)
        for axis in ("x", "y"):
            for quantity, channel, derivative in (("position", f"{axis}.reference", False),
                                                  ("velocity", f"{axis}.reference", True),
                                                  ("disturbance", f"{axis}.disturbance", False)):
                self.register_variable(Real(
                    f"{axis}.{quantity}", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                    description=f"{axis} axis: {quantity}",
                    getter=lambda c=channel, d=derivative: self._output(c, d)), nested=False)

    def _set(self, key: str, value) -> None:
        self.values[key] = value
        self.signals.clear()

    def _signal(self, channel: str) -> signals.Signal:
        if channel not in self.signals:
            params = {name: self.values[f"{channel}.{name}"] for name in PARAMETERS}
            self.signals[channel] = make_signal(self.values[f"{channel}.kind"], params)
        return self.signals[channel]

    def _output(self, channel: str, derivative: bool) -> float:
        try:
            signal = self._signal(channel)
        except ValueError:
            return float("nan")
        return signal.derivative(self.time) if derivative else signal.value(self.time)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.time = float(start_time)

    def _setup(self) -> None:
        for channel in CHANNELS:
            try:
                self._signal(channel)
            except ValueError as exc:
                raise ValueError(f"{channel}.{exc}") from None

    def _advance(self, current_time: float, step_size: float) -> None:
        self.time = current_time + step_size

    def _restored(self) -> None:
        self.signals.clear()
