"""FMU slave: the scenario's references and disturbances as outputs, for hosts without scenario files.

Four channels: ``x.reference``, ``y.reference`` (outputs ``<axis>.position``
and ``<axis>.velocity``, the signal and its time derivative) and
``x.disturbance``, ``y.disturbance`` (output ``<axis>.T_L``, the stage's
input of that name; no output is named like a channel, so every name is a
leaf of one tree).  Each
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
from trajectory_slave_lib.models import signals, units

CHANNELS = ("x.reference", "y.reference", "x.disturbance", "y.disturbance")
#: each axis' outputs: name -> (channel kind, derivative of the signal?, unit)
OUTPUTS = {"position": ("reference", False, units.ANGLE), "velocity": ("reference", True, units.ANGULAR_VELOCITY),
           "T_L": ("disturbance", False, units.TORQUE)}
CONSTANT, SINE, STEP = 0, 1, 2
#: what a sine's derivative depends on
SINE_SHAPE = ("amplitude", "angular_frequency", "phase")
#: each parameter's description and unit (None: the unit of the channel's signal)
PARAMETERS = {
    "value": ("constant level; the level after a step", None),
    "before": ("a step's level before its time", None),
    "time": ("a step's time", units.TIME),
    "amplitude": ("sine amplitude", None),
    "angular_frequency": ("sine angular frequency", units.ANGULAR_VELOCITY),
    "phase": ("sine phase (pi/2: a cosine)", units.ANGLE),
    "offset": ("sine offset", None),
}
#: the unit of each channel kind's signal
SIGNAL_UNITS = {"reference": units.ANGLE, "disturbance": units.TORQUE}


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

    output_dependencies = {f"{a}.{name}": [] for a in ("x", "y") for name in OUTPUTS}
    #: a channel's value depends on its kind and every parameter; its derivative (velocity) on those of a sine's
    #: but the offset (a constant's and a step's are 0)
    initial_dependencies = {f"{a}.{name}": [f"{a}.{kind}.kind", *(f"{a}.{kind}.{p}" for p in PARAMETERS
                                                                   if not derivative or p in SINE_SHAPE)]
                            for a in ("x", "y") for name, (kind, derivative, _) in OUTPUTS.items()}
    variable_units = {**{f"{a}.{name}": unit for a in ("x", "y") for name, (_, _, unit) in OUTPUTS.items()},
                      **{f"{channel}.{name}": unit or SIGNAL_UNITS[channel.split(".")[1]]
                         for channel in CHANNELS for name, (_, unit) in PARAMETERS.items()}}
    state_attributes = ("time", "values")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.values: dict[str, float] = {}
        self.signals: dict[str, signals.Signal] = {}
        for channel in CHANNELS:
            self.values[f"{channel}.kind"] = CONSTANT
            self.register_stored(Integer(
                f"{channel}.kind", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=f"{channel}: 0 constant, 1 sine, 2 step"),
                setter=lambda v, c=channel: self._set(f"{c}.kind", int(v)))
            for name, (text, _) in PARAMETERS.items():
                key = f"{channel}.{name}"
                self.values[key] = 0.0
                self.register_stored(Real(
                    key, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                    description=f"{channel}: {text}"), setter=lambda v, k=key: self._set(k, float(v)))
        for axis in ("x", "y"):
            for quantity, (kind, derivative, _) in OUTPUTS.items():
                self.register_variable(Real(
                    f"{axis}.{quantity}", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                    description=f"{axis} axis: {kind} {quantity}",
                    getter=lambda c=f"{axis}.{kind}", d=derivative: self._output(c, d)), nested=False)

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
