"""A PID position controller for one axis: the baseline the adaptive fuzzy controller is compared with.

    e   = y_m - x,   e' = y_m' - x'
    i_q = kp e + ki z + kd e'        z' = e   (the integral of the position error)

The derivative term uses the measured velocity, so no derivative filter is
needed.  The integral removes the steady error a constant load torque leaves.
"""
from __future__ import annotations

from dataclasses import dataclass

from . import units
from .ranges import NON_NEGATIVE, Range, check

#: the gains' units (``units.DEFINITIONS``): each term of i_q is a current (A)
GAIN_UNITS = {"kp": "A/rad", "ki": "A/(rad.s)", "kd": "A.s/rad"}
#: the integral of the position error
INTEGRAL_UNIT = "rad.s"
#: the PID controller FMU's variables with a unit
VARIABLE_UNITS = {**units.CONTROLLER_UNITS, "integral": INTEGRAL_UNIT, **GAIN_UNITS}


#: the gains' valid values
RANGES: dict[str, Range] = {"kp": NON_NEGATIVE, "ki": NON_NEGATIVE, "kd": NON_NEGATIVE}


@dataclass(frozen=True)
class PidParameters:
    kp: float = 100.0
    ki: float = 500.0
    kd: float = 4.0

    def __post_init__(self) -> None:
        for name, valid in RANGES.items():
            check(name, getattr(self, name), valid)


def command(p: PidParameters, error: tuple[float, float], integral: float) -> float:
    """i_q from the errors of position and velocity and the integral of the position error."""
    return p.kp * error[0] + p.ki * integral + p.kd * error[1]


def integral_rate(error: tuple[float, float]) -> float:
    return error[0]
