"""The units of the project's quantities, written once: the FMUs declare them, the results carry them.

A unit is named as FMI 2.0 writes it (``N.m``, ``kg.m2``, ``N.m.s/rad``) and
defined by its exponents of the SI base units (``<BaseUnit kg="1" m="2" .../>``).
The angle keeps its own base unit ``rad``, as FMI 2.0 allows, so that a
position (rad) and a velocity (rad/s) differ from a time or a plain number.
The model modules name the units of their parameters (``stage.PARAMETER_UNITS``,
``pid.GAIN_UNITS``); this module names the shared quantities and defines every unit.
"""
from __future__ import annotations

ANGLE = "rad"
ANGULAR_VELOCITY = "rad/s"
CURRENT = "A"
TORQUE = "N.m"
TIME = "s"

#: the interface both controllers share: what they measure and their current command
CONTROLLER_UNITS = {"reference_position": ANGLE, "reference_velocity": ANGULAR_VELOCITY,
                    "position": ANGLE, "velocity": ANGULAR_VELOCITY, "i_q": CURRENT}

#: each unit's exponents of the SI base units (FMI 2.0 ``BaseUnit`` attributes: kg, m, s, A, K, mol, cd, rad)
DEFINITIONS: dict[str, dict[str, int]] = {
    "rad": {"rad": 1},
    "rad/s": {"s": -1, "rad": 1},
    "rad.s": {"s": 1, "rad": 1},
    "s": {"s": 1},
    "A": {"A": 1},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "A/rad": {"A": 1, "rad": -1},
    "A/(rad.s)": {"s": -1, "A": 1, "rad": -1},
    "A.s/rad": {"s": 1, "A": 1, "rad": -1},
}
