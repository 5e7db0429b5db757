"""The fuzzy basis of the direct adaptive fuzzy controller (paper eq. 9-11).

Six membership functions per input (section 4), product inference and the
centre-average defuzzifier give ``u_D = theta^T xi(z)`` with the 36-element
basis ``xi``.  Rule ``l = 6 (l1 - 1) + l2`` (1-based) pairs set ``l1`` of the
first input with set ``l2`` of the second, so ``theta[l]`` is the FMU variable
``theta[l]``.
"""
from __future__ import annotations

from math import exp, tanh

SET_NAMES: tuple[str, ...] = ("N3", "N2", "N1", "P1", "P2", "P3")
SETS_PER_INPUT = len(SET_NAMES)
RULE_COUNT = SETS_PER_INPUT ** 2


def memberships(z: float) -> tuple[float, ...]:
    """Degrees of membership of ``z`` in N3, N2, N1, P1, P2, P3 (section 4).

    The sigmoids ``1 / (1 + exp(+-5 (z -+ 2)))`` are written ``0.5 (1 - tanh(...))`` so that no large ``|z|``
    overflows.  Plain floats: for six values numpy's per-call cost is most of the time.
    """
    return (0.5 * (1.0 - tanh(0.5 * (5.0 * (z + 2.0)))),     # N3 = 1/(1 + exp(5(z + 2)))
            exp(-((z + 1.5) ** 2)),                          # N2
            exp(-((z + 0.5) ** 2)),                          # N1
            exp(-((z - 0.5) ** 2)),                          # P1
            exp(-((z - 1.5) ** 2)),                          # P2
            0.5 * (1.0 - tanh(0.5 * (-5.0 * (z - 2.0)))))    # P3 = 1/(1 + exp(-5(z - 2)))


def basis(z1: float, z2: float) -> list[float]:
    """The fuzzy basis functions xi(z) of eq. 11, rule ``l = 6 (l1 - 1) + l2`` at index ``l - 1``; they sum to one.

    Plain floats, each ``a * b / d``: for 36 values a list costs less than numpy's per-call overhead, and the
    control law's sum over them (``adaptive_fuzzy.AdaptiveFuzzyLaw.control``) is exactly rounded, which no
    BLAS dot is.

    The denominator of eq. 11, the sum over all rules of the products, is the
    product of the two membership sums, which is never zero: for any real
    input either a Gaussian or one of the sigmoids is clearly positive.
    """
    m1 = memberships(z1)
    m2 = memberships(z2)
    d = sum(m1) * sum(m2)
    return [a * b / d for a in m1 for b in m2]
