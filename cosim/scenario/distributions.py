"""A Monte Carlo sweep's distributions: ``{normal: [mean, std], min: 0.05}`` read, its support, and its draws.

Kinds: ``uniform: [low, high]``, ``normal: [mean, std]``, ``lognormal: [mu, sigma]`` (``log X`` is
normal with mean ``mu`` and standard deviation ``sigma``, numpy's convention).  ``min`` and ``max``
truncate by inverse-CDF truncation: each draw is one uniform number ``u`` in [0, 1) mapped through the
inverse of the distribution's CDF restricted to [min, max].  So every draw costs one random number, never a
rejection loop, and a case's values do not depend on how many draws other cases needed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.models.ranges import Range
from cosim.scenario.reader import Reader, describe, is_number

KINDS = ("uniform", "normal", "lognormal")
DISTRIBUTION_KEYS = (*KINDS, "min", "max")


@dataclass(frozen=True)
class Distribution:
    """``kind`` with its two parameters, truncated to [low, high] (infinite: not truncated)."""

    kind: str
    a: float
    b: float
    low: float = -math.inf
    high: float = math.inf

    def __str__(self) -> str:
        cut = "".join(f", {name}: {value:g}" for name, value in (("min", self.low), ("max", self.high))
                      if math.isfinite(value))
        return f"{self.kind} [{self.a:g}, {self.b:g}]{cut}"

    def support(self) -> Range:
        """Every value a draw can take."""
        own = {"uniform": Range(self.a, self.b), "normal": Range(),
               "lognormal": Range(0.0, low_open=True)}[self.kind]
        low, low_open = (self.low, False) if self.low > own.low else (own.low, own.low_open)
        high, high_open = (self.high, False) if self.high < own.high else (own.high, own.high_open)
        return Range(low, high, low_open, high_open)

    def draw(self, u: float) -> float:
        """The value of the uniform number ``u`` in [0, 1): the truncated distribution's inverse CDF at ``u``."""
        if self.kind == "uniform":
            low, high = max(self.a, self.low), min(self.b, self.high)
            return low + u * (high - low)
        from scipy.stats import truncnorm

        if self.kind == "normal":
            mean, std, low, high = self.a, self.b, self.low, self.high
        else:                                             # lognormal: a truncated normal of log X
            mean, std = self.a, self.b
            low = math.log(self.low) if self.low > 0.0 else -math.inf
            high = math.log(self.high) if math.isfinite(self.high) else math.inf
        value = float(truncnorm.ppf(u, (low - mean) / std, (high - mean) / std, loc=mean, scale=std))
        value = math.exp(value) if self.kind == "lognormal" else value
        return min(max(value, self.low), self.high)       # the last bit of rounding: never outside [min, max]


def read_distribution(r: Reader) -> Distribution:
    """The distribution in the mapping ``r`` reads: one kind with its two numbers, and ``min``/``max``."""
    r.check_keys(DISTRIBUTION_KEYS)
    kinds = [kind for kind in KINDS if r.has(kind)]
    if len(kinds) != 1:
        r.fail(f"expected one distribution of {', '.join(KINDS)}, found {len(kinds)}")
    kind = kinds[0]
    pair = r.data[kind]
    if not (isinstance(pair, list) and len(pair) == 2 and all(is_number(v) for v in pair)):
        r.fail(f"expected a list of two finite numbers, found {describe(pair)}", kind)
    a, b = float(pair[0]), float(pair[1])
    if kind == "uniform" and not a < b:
        r.fail(f"expected [low, high] with low < high, found [{a:g}, {b:g}]", kind)
    if kind != "uniform" and not b > 0.0:
        r.fail(f"expected [{'mean, std' if kind == 'normal' else 'mu, sigma'}] with a standard deviation > 0, "
               f"found [{a:g}, {b:g}]", kind)
    low, high = r.number("min", -math.inf), r.number("max", math.inf)
    distribution = Distribution(kind, a, b, low, high)
    own = Distribution(kind, a, b).support()
    if not low < high or not (max(low, own.low) < min(high, own.high)):
        r.fail(f"min {low:g} and max {high:g} leave no values of {kind} [{a:g}, {b:g}] to draw")
    return distribution
