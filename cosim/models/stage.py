"""Single-axis stage dynamics with Stribeck friction (paper eq. 1-3).

    theta'' = -(B/J) theta' + (Kt/J) i_q - (T_L + T_f(theta'))/J
    T_f(v)  = Fc sgn(v) + (Fs - Fc) exp(-(v/vs)^2) sgn(v) + Kv v

The paper writes the friction in N and m/s and the rest in N m and rad; the
model uses one generalized coordinate per axis, so ``v`` is ``theta'`` and the
friction is a torque in the same unit as ``T_L`` (see README, "Choices").
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Callable, Mapping

from . import units
from .ranges import ANY, NON_NEGATIVE, POSITIVE, Range, check


@dataclass(frozen=True)
class AxisParameters:
    """Parameters of one axis; defaults are Table 1's X axis."""

    Kt: float = 0.96          # torque constant
    J: float = 2.9e-3         # moment of inertia
    B: float = 0.1003         # damping
    Fc: float = 0.15          # Coulomb friction
    Fs: float = 0.09          # static friction (Table 1 has Fs < Fc, kept as printed)
    vs: float = 10.0          # Stribeck velocity
    Kv: float = 0.02          # viscous friction coefficient (Table 1's alpha)
    sgn_epsilon: float = 0.0  # 0: sharp sgn(v); > 0: tanh(v / sgn_epsilon)

    def __post_init__(self) -> None:
        for name in ("J", "vs", "Kt", "B", "Fc", "Fs", "Kv", "sgn_epsilon"):
            check(name, getattr(self, name), RANGES[name])

    def with_values(self, **values: float) -> "AxisParameters":
        return replace(self, **values)


PARAMETER_NAMES: tuple[str, ...] = tuple(f.name for f in fields(AxisParameters))
#: each parameter's valid values (the model refuses others)
RANGES: dict[str, Range] = {"Kt": ANY, "J": POSITIVE, "B": ANY, "Fc": ANY, "Fs": ANY, "vs": POSITIVE, "Kv": ANY,
                            "sgn_epsilon": NON_NEGATIVE}
#: each parameter's unit (``units.DEFINITIONS``); the friction is a torque, its velocities are the axis' (rad/s)
PARAMETER_UNITS: dict[str, str] = {"Kt": "N.m/A", "J": "kg.m2", "B": "N.m.s/rad", "Fc": units.TORQUE,
                                   "Fs": units.TORQUE, "vs": units.ANGULAR_VELOCITY, "Kv": "N.m.s/rad",
                                   "sgn_epsilon": units.ANGULAR_VELOCITY}
#: every variable of one axis with a unit: its parameters, start values, inputs and outputs (the stage FMU's
#: ``<axis>.<name>``, the monolithic model's ``stage.<axis>.<name>``)
VARIABLE_UNITS: dict[str, str] = {**PARAMETER_UNITS, "position_start": units.ANGLE,
                                  "velocity_start": units.ANGULAR_VELOCITY, "i_q": units.CURRENT,
                                  "T_L": units.TORQUE, "position": units.ANGLE, "velocity": units.ANGULAR_VELOCITY}

#: x(0) = [1 0] of section 4: initial (position, velocity) of each axis.
INITIAL_STATE = (1.0, 0.0)

#: Table 1 of the paper.
X_AXIS = AxisParameters()
Y_AXIS = AxisParameters(J=2.79e-3, B=0.1015)
DEFAULTS = {"x": X_AXIS, "y": Y_AXIS}


def axis_parameters(values: Mapping[str, float], axis: str) -> AxisParameters:
    """One axis' parameters from values by FMI name (``x.Fc``), Table 1's where none is given.

    Raises ValueError for a value the model refuses.
    """
    return DEFAULTS[axis].with_values(**{n: float(values[f"{axis}.{n}"]) for n in PARAMETER_NAMES
                                         if f"{axis}.{n}" in values})


def acceleration_at(p: AxisParameters, i_q: float, load_torque: float,
                    direction: float | None = None) -> Callable[[float], float]:
    """theta''(theta') of eq. 1 with the inputs held: the field-oriented torque ``T_e = Kt i_q`` of eq. 3.1 and
    the Stribeck friction of eq. 2, where ``sgn(v)`` is sharp for ``sgn_epsilon == 0``, else ``tanh(v/sgn_epsilon)``.

    The one place these formulas are written.  It returns a function of ``v`` over plain floats and local
    constants because the stage's RK4 calls it four times an internal step for each axis.  ``direction``
    replaces ``sgn(v)`` when given: an event-located solver integrates each stretch of motion with the sign of
    the branch it is on.
    """
    minus_b, torque, fc, stribeck, vs, kv, j, epsilon = (-p.B, p.Kt * i_q, p.Fc, p.Fs - p.Fc, p.vs, p.Kv, p.J,
                                                         p.sgn_epsilon)
    exp, tanh = math.exp, math.tanh

    def acceleration(v: float) -> float:
        if direction is not None:
            s = direction
        elif epsilon > 0.0:
            s = tanh(v / epsilon)
        else:
            s = 1.0 if v > 0.0 else -1.0 if v < 0.0 else 0.0
        return (minus_b * v + torque - load_torque - (fc * s + stribeck * exp(-((v / vs) ** 2)) * s + kv * v)) / j

    return acceleration


def acceleration(v: float, i_q: float, load_torque: float, p: AxisParameters,
                 direction: float | None = None) -> float:
    """theta'' of eq. 1 at one velocity (``acceleration_at``)."""
    return acceleration_at(p, i_q, load_torque, direction)(v)


def derivative(state: tuple[float, float], i_q: float, load_torque: float,
               p: AxisParameters) -> tuple[float, float]:
    """Right-hand side of the axis ODE for ``state = (theta, theta')``."""
    return state[1], acceleration(state[1], i_q, load_torque, p)
