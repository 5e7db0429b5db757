"""The controllers as parts of the monolithic ODE: their states, command and state rates, from cosim.models.

Each model is built from the parameter values its FMU instance gets (by FMI
name) and knows the FMI names of its states, so that the monolithic model's
columns match the co-simulation's.  Which model an instance gets follows
from its FMU (the model name).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Protocol, Sequence

import numpy as np

from cosim.errors import CosimError
from cosim.models import adaptive_fuzzy, pid

Reference = tuple[float, float]
Measured = tuple[float, float]


class ControllerModel(Protocol):
    state_names: tuple[str, ...]
    #: the controller FMU's variables with a unit (the table its build declares them from)
    variable_units: Mapping[str, str]

    def initial_state(self) -> np.ndarray: ...

    def evaluate(self, reference: Reference, measured: Measured, state: Sequence[float]
                 ) -> tuple[float, Sequence[float]]:
        """The command ``i_q`` and the rate of the controller's state (a list or an array of floats)."""


def refuse_unknown(params: Mapping, known: set[str], instance: str) -> None:
    """Refuse a parameter name the monolithic model has no counterpart for (rather than ignore it)."""
    unknown = sorted(set(params) - known)
    if unknown:
        raise CosimError(f"instance {instance!r}: parameter(s) {', '.join(unknown)} have no counterpart "
                         f"in the monolithic model")


AFC_DESIGN = ("k1", "k2", "r", "q11", "q12", "q22")


@dataclass(frozen=True)
class AdaptiveFuzzyModel:
    params: adaptive_fuzzy.AdaptiveFuzzyParameters
    theta_start: tuple[float, ...]
    law: adaptive_fuzzy.AdaptiveFuzzyLaw = field(init=False, compare=False, repr=False)
    state_names = adaptive_fuzzy.THETA_NAMES
    variable_units = adaptive_fuzzy.VARIABLE_UNITS

    def __post_init__(self) -> None:
        object.__setattr__(self, "law", adaptive_fuzzy.AdaptiveFuzzyLaw(self.params))

    @classmethod
    def from_parameters(cls, params: Mapping[str, float | int], instance: str) -> "AdaptiveFuzzyModel":
        refuse_unknown(params, {*AFC_DESIGN, "fuzzy_inputs", *adaptive_fuzzy.THETA_START_NAMES}, instance)
        defaults = adaptive_fuzzy.AdaptiveFuzzyParameters()
        try:
            design = adaptive_fuzzy.AdaptiveFuzzyParameters(
                **{n: float(params.get(n, getattr(defaults, n))) for n in AFC_DESIGN},
                fuzzy_inputs=int(params.get("fuzzy_inputs", defaults.fuzzy_inputs)))
            return cls(design, tuple(float(params.get(name, 0.0)) for name in adaptive_fuzzy.THETA_START_NAMES))
        except ValueError as exc:
            raise CosimError(f"instance {instance!r}: {exc}") from None

    def initial_state(self) -> np.ndarray:
        return np.array(self.theta_start)

    def evaluate(self, reference: Reference, measured: Measured, state: Sequence[float]) -> tuple[float, list[float]]:
        xi = self.law.basis(reference, measured)
        return self.law.control(state, xi), self.law.theta_rate(reference, measured, xi)


@dataclass(frozen=True)
class PidModel:
    params: pid.PidParameters
    integral_start: float = 0.0
    state_names = ("integral",)
    variable_units = pid.VARIABLE_UNITS

    @classmethod
    def from_parameters(cls, params: Mapping[str, float | int], instance: str) -> "PidModel":
        refuse_unknown(params, {"kp", "ki", "kd", "integral"}, instance)
        defaults = pid.PidParameters()
        try:
            gains = pid.PidParameters(**{n: float(params.get(n, getattr(defaults, n))) for n in ("kp", "ki", "kd")})
        except ValueError as exc:
            raise CosimError(f"instance {instance!r}: {exc}") from None
        return cls(gains, float(params.get("integral", 0.0)))

    def initial_state(self) -> np.ndarray:
        return np.array([self.integral_start])

    def evaluate(self, reference: Reference, measured: Measured, state: Sequence[float]) -> tuple[float, list[float]]:
        error = adaptive_fuzzy.tracking_error(reference, measured)
        return pid.command(self.params, error, float(state[0])), [pid.integral_rate(error)]


#: FMU model name -> the controller model of its instances
BY_MODEL_NAME = {"AdaptiveFuzzyController": AdaptiveFuzzyModel, "PidController": PidModel}


def controller_model(model_name: str, params: Mapping[str, float | int], instance: str) -> ControllerModel:
    if model_name not in BY_MODEL_NAME:
        raise CosimError(f"instance {instance!r}: the monolithic model has no controller for FMU {model_name!r} "
                         f"(it knows {', '.join(BY_MODEL_NAME)})")
    return BY_MODEL_NAME[model_name].from_parameters(params, instance)
