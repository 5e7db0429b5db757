"""FMU slave: the two-axis X-Y linear stage of the paper (eq. 1-3, Table 1).

Inputs per axis: current command ``i_q`` and disturbance torque ``T_L``;
outputs per axis: ``position`` and ``velocity``.  Each communication step is
integrated with inputs held constant, in equal internal steps of at most
``max_internal_step`` by the method ``integrator`` (1 Euler, 2 Heun, 4 RK4).
The physics lives in ``xystage_slave_lib.models`` (a copy of ``cosim.models``).
"""
from __future__ import annotations

import math

from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial
from xystage_slave_lib import support
from xystage_slave_lib.models import integrators, stage, units

AXES = {"x": stage.X_AXIS, "y": stage.Y_AXIS}
DESCRIPTIONS = {
    "Kt": "torque constant", "J": "moment of inertia", "B": "damping coefficient",
    "Fc": "Coulomb friction", "Fs": "static friction", "vs": "Stribeck velocity",
    "Kv": "viscous friction coefficient (Table 1 alpha)",
    "sgn_epsilon": "0: sharp sgn(v) in the friction; > 0: tanh(v/sgn_epsilon)",
}


class XYStage(support.SlaveBase):
    author = "cosim project"
    description = "X-Y linear stage with Stribeck friction (Adaptive Fuzzy Control for Linear Motion Stage, eq. 1-3)"

    #: Outputs are states: they depend on no input directly.
    output_dependencies = {f"{a}.{q}": [] for a in AXES for q in ("position", "velocity")}
    #: after initialization each state is its start value
    initial_dependencies = {f"{a}.{q}": [f"{a}.{q}_start"] for a in AXES for q in ("position", "velocity")}
    variable_units = {"max_internal_step": units.TIME,
             **{f"{a}.{n}": u for a in AXES for n, u in stage.VARIABLE_UNITS.items()}}
    state_attributes = ("values", "started")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.values: dict[str, float] = {"integrator": integrators.RK4, "max_internal_step": 1e-4}
        self.started = False
        self.params_dirty = True
        self.axis_params: dict[str, stage.AxisParameters] = {}
        #: each axis' names of i_q, T_L, position and velocity in ``values``
        self.axis_keys = {a: tuple(f"{a}.{q}" for q in ("i_q", "T_L", "position", "velocity")) for a in AXES}
        #: setting one of these rebuilds the axis parameters before the next step
        self.parameter_names = {"integrator", "max_internal_step",
                                *(f"{a}.{n}" for a in AXES for n in stage.PARAMETER_NAMES)}
        self.register_stored(Integer(
            "integrator", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
            description="integration method: 1 explicit Euler, 2 Heun, 4 classical Runge-Kutta"),
            setter=lambda v: self._set("integrator", int(v)))
        self._register_real("max_internal_step", Fmi2Causality.parameter, Fmi2Variability.fixed,
                            "longest internal integration step")
        for axis, defaults in AXES.items():
            for name in stage.PARAMETER_NAMES:
                self.values[f"{axis}.{name}"] = float(getattr(defaults, name))
                self._register_real(f"{axis}.{name}", Fmi2Causality.parameter, Fmi2Variability.tunable,
                                    f"{axis} axis: {DESCRIPTIONS[name]}")
            position, velocity = stage.INITIAL_STATE
            self.values.update({f"{axis}.position_start": position, f"{axis}.velocity_start": velocity,
                                f"{axis}.i_q": 0.0, f"{axis}.T_L": 0.0,
                                f"{axis}.position": position, f"{axis}.velocity": velocity})
            self._register_real(f"{axis}.position_start", Fmi2Causality.parameter, Fmi2Variability.fixed,
                                f"{axis} axis: initial position")
            self._register_real(f"{axis}.velocity_start", Fmi2Causality.parameter, Fmi2Variability.fixed,
                                f"{axis} axis: initial velocity")
            self._register_real(f"{axis}.i_q", Fmi2Causality.input, None, f"{axis} axis: q-axis current command")
            self._register_real(f"{axis}.T_L", Fmi2Causality.input, None,
                                f"{axis} axis: external disturbance torque T_L")
            for quantity in ("position", "velocity"):
                self._register_real(f"{axis}.{quantity}", Fmi2Causality.output, None,
                                    f"{axis} axis: {quantity}", initial=Fmi2Initial.calculated)

    def _register_real(self, name, causality, variability, description, initial=None):
        """Inputs and outputs are stored plainly; a start value or a parameter has a setter of its own."""
        own = name.endswith("_start") or name in self.parameter_names
        self.register_stored(Real(name, causality=causality, variability=variability, description=description,
                                  initial=initial), setter=(lambda v: self._set(name, float(v))) if own else None)

    def _set(self, name: str, value: float) -> None:
        self.values[name] = value
        if name.endswith("_start") and not self.started:
            self.values[name[: -len("_start")]] = value
        elif name in self.parameter_names:
            self.params_dirty = True

    def _update_parameters(self) -> None:
        self.axis_params = {
            axis: stage.AxisParameters(**{n: self.values[f"{axis}.{n}"] for n in stage.PARAMETER_NAMES})
            for axis in AXES}
        if self.values["integrator"] not in integrators.METHODS:
            raise ValueError(f"integrator must be one of {sorted(integrators.METHODS)}, "
                             f"got {self.values['integrator']}")
        if not self.values["max_internal_step"] > 0.0:
            raise ValueError(f"max_internal_step must be > 0, got {self.values['max_internal_step']}")
        self.params_dirty = False

    def _setup(self) -> None:
        self._update_parameters()

    def exit_initialization_mode(self):
        super().exit_initialization_mode()
        for axis in AXES:
            self.values[f"{axis}.position"] = self.values[f"{axis}.position_start"]
            self.values[f"{axis}.velocity"] = self.values[f"{axis}.velocity_start"]
        self.started = True

    def _advance(self, current_time: float, step_size: float) -> None:
        if self.params_dirty:
            self._update_parameters()
        values = self.values
        max_step, method = values["max_internal_step"], values["integrator"]
        for axis, (i_q, load, position, velocity) in self.axis_keys.items():
            x, v = integrators.integrate(stage.acceleration_at(self.axis_params[axis], values[i_q], values[load]),
                                         values[position], values[velocity], step_size, max_step, method)
            if not (math.isfinite(x) and math.isfinite(v)):
                raise FloatingPointError(f"{axis} axis state became non-finite at t={current_time + step_size!r}")
            values[position], values[velocity] = x, v

    def _restored(self) -> None:
        self.params_dirty = True
