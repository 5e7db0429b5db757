"""Wang's direct adaptive fuzzy controller (paper eq. 6-20).

    e      = (y_m - x, y_m' - x')
    u      = theta^T xi(z),           z = (x, x') or (e, e')
    theta' = r (e^T p_n) xi(z),       p_n = last column of P
    A^T P + P A = -Q,                 A = [[0, 1], [-k2, -k1]]

``k1`` and ``k2`` are named as in the paper's matrix ``A``, so the error
polynomial is ``s^2 + k1 s + k2``.  The paper also defines
``k = (k_n, ..., k_1)``, which a careful reader may take the other way round;
that reading is the scenario ``paper_gains_swapped.yaml``.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from math import fsum
from operator import mul

import numpy as np

from . import fuzzy, units
from .ranges import POSITIVE, Range, check

#: How the fuzzy inputs ``z`` are formed, as exposed by the FMU parameter ``fuzzy_inputs``.
FUZZY_INPUTS_STATE = 0   # z = (x, x'), as printed in section 4
FUZZY_INPUTS_ERROR = 1   # z = (e, e')
FUZZY_INPUT_NAMES = {FUZZY_INPUTS_STATE: "state", FUZZY_INPUTS_ERROR: "error"}

#: FMI names of the adaptive parameters theta (the controller's state) and of their start values (parameters)
THETA_NAMES = tuple(f"theta[{i + 1}]" for i in range(fuzzy.RULE_COUNT))
THETA_START_NAMES = tuple(f"theta_start[{i + 1}]" for i in range(fuzzy.RULE_COUNT))
#: the controller FMU's variables with a unit: the design parameters are plain numbers; theta holds the rules'
#: currents (i_q = theta^T xi, xi unitless)
VARIABLE_UNITS = {**units.CONTROLLER_UNITS, **{name: units.CURRENT for name in (*THETA_START_NAMES, *THETA_NAMES)}}


#: the design parameters' valid values, one at a time (Q must also be positive definite as a whole)
RANGES: dict[str, Range] = {"k1": POSITIVE, "k2": POSITIVE, "r": POSITIVE}


@dataclass(frozen=True)
class AdaptiveFuzzyParameters:
    """Design parameters; defaults are section 4's."""

    k1: float = 1.0
    k2: float = 10.0
    r: float = 50.0
    q11: float = 50.0
    q12: float = 0.0
    q22: float = 50.0
    fuzzy_inputs: int = FUZZY_INPUTS_STATE

    def __post_init__(self) -> None:
        for name, valid in RANGES.items():
            check(name, getattr(self, name), valid, "A must be Hurwitz, r positive")
        q = self.Q
        if not np.all(np.isfinite(q)) or np.any(np.linalg.eigvalsh(q) <= 0.0):
            raise ValueError(f"Q = [[q11, q12], [q12, q22]] must be positive definite, got {q.tolist()}")
        if self.fuzzy_inputs not in FUZZY_INPUT_NAMES:
            raise ValueError(f"fuzzy_inputs must be one of {sorted(FUZZY_INPUT_NAMES)} "
                             f"({FUZZY_INPUT_NAMES}), got {self.fuzzy_inputs!r}")

    @property
    def A(self) -> np.ndarray:
        return np.array([[0.0, 1.0], [-self.k2, -self.k1]])

    @property
    def Q(self) -> np.ndarray:
        return np.array([[self.q11, self.q12], [self.q12, self.q22]])


def solve_lyapunov(params: AdaptiveFuzzyParameters) -> np.ndarray:
    """``P`` of ``A^T P + P A = -Q`` for ``A = [[0, 1], [-k2, -k1]]``, in closed form.

    The three distinct entries of the equation give ``-2 k2 p12 = -q11``, ``2 (p12 - k1 p22) = -q22`` and
    ``p11 - k1 p12 - k2 p22 = -q12``.  Plain arithmetic rather than a linear solve: LAPACK's kernels, chosen
    for the CPU, may round differently, and ``p_n`` feeds every step of the adaptation.
    """
    k1, k2 = params.k1, params.k2
    p12 = params.q11 / (2.0 * k2)
    p22 = (p12 + 0.5 * params.q22) / k1
    p11 = k1 * p12 + k2 * p22 - params.q12
    return np.array([[p11, p12], [p12, p22]])


class AdaptiveFuzzyLaw:
    """The control and adaptation laws for fixed design parameters."""

    def __init__(self, params: AdaptiveFuzzyParameters) -> None:
        self.params = params
        self.P = solve_lyapunov(params)
        if np.any(np.linalg.eigvalsh(self.P) <= 0.0):
            raise ValueError(f"P = {self.P.tolist()} is not positive definite")
        self.p_n = self.P[:, -1].copy()
        #: plain floats of the hot path
        self.r, self.p_n0, self.p_n1 = float(params.r), float(self.p_n[0]), float(self.p_n[1])
        self.error_inputs = params.fuzzy_inputs == FUZZY_INPUTS_ERROR

    def basis(self, reference: tuple[float, float], state: tuple[float, float]) -> list[float]:
        """xi(z) for reference ``(y_m, y_m')`` and measured state ``(x, x')``, z the state or the error ``e``
        (written out: this runs twice per macro step of each controller)."""
        if self.error_inputs:
            return fuzzy.basis(reference[0] - state[0], reference[1] - state[1])
        return fuzzy.basis(state[0], state[1])

    @staticmethod
    def control(theta: Sequence[float], xi: Sequence[float]) -> float:
        """u = theta^T xi (eq. 10), the exactly rounded sum of the 36 products (``math.fsum``).

        Not numpy's dot: OpenBLAS picks its dot kernel for the CPU it runs on, and the kernels sum in different
        orders, so the same run gave other numbers on another CPU (``circle_error_controlled``'s 10 s eq. 21 by
        2.7e-3, a Jacobi divergence 2.8 ms later, since the step control and the stick-slip bursts turn round-off
        into other trajectories).  An exactly rounded sum depends on no order, CPU or library."""
        return fsum(map(mul, theta, xi))

    def rate_gain(self, reference: tuple[float, float], state: tuple[float, float]) -> float:
        """r e^T p_n: theta' = rate_gain xi (the adaptive law below eq. 19)."""
        return self.r * ((reference[0] - state[0]) * self.p_n0 + (reference[1] - state[1]) * self.p_n1)

    def theta_rate(self, reference: tuple[float, float], state: tuple[float, float],
                   xi: Sequence[float]) -> list[float]:
        """theta' = r e^T p_n xi."""
        gain = self.rate_gain(reference, state)
        return [gain * x for x in xi]

    def advanced(self, theta: Sequence[float], reference: tuple[float, float], state: tuple[float, float],
                 xi: Sequence[float], h: float) -> list[float]:
        """theta + h theta': with the inputs held over a step the rate is constant, so this is exact."""
        gain = self.rate_gain(reference, state)
        return [t + h * (gain * x) for t, x in zip(theta, xi)]


def tracking_error(reference: tuple[float, float], state: tuple[float, float]) -> tuple[float, float]:
    """e = y_m - x, for position and velocity."""
    return reference[0] - state[0], reference[1] - state[1]
