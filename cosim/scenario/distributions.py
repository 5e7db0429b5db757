"""A Monte Carlo sweep's distributions: ``{normal: [mean, std], min: 0.05}`` read, its support, and its draws.

Kinds: ``uniform: [low, high]``, ``normal: [mean, std]``, ``lognormal: [mu, sigma]`` (``log X`` is
normal with mean ``mu`` and standard deviation ``sigma``, numpy's convention).  ``min`` and ``max``
truncate by inverse-CDF truncation: each draw is one uniform number ``u`` in [0, 1) mapped through the
inverse of the distribution's CDF restricted to [min, max].  So every draw costs one random number, never a
rejection loop, and a case's values do not depend on how many draws other cases needed.  ``round: 0.001``
rounds each draw to the nearest multiple of 0.001 inside the support (a random time of a friction step: a
breakpoint at any float time would need a time base of 1e-9 s; one on a millisecond does not).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.models.ranges import Range
from cosim.scenario.reader import Reader, describe, is_number

KINDS = ("uniform", "normal", "lognormal")
DISTRIBUTION_KEYS = (*KINDS, "min", "max", "round")


@dataclass(frozen=True)
class Distribution:
    """``kind`` with its two parameters, truncated to [low, high] (infinite: not truncated)."""

    kind: str
    a: float
    b: float
    low: float = -math.inf
    high: float = math.inf
    #: draws are rounded to multiples of this (None: not rounded)
    round: float | None = None

    def __str__(self) -> str:
        cut = "".join(f", {name}: {value:g}" for name, value in (("min", self.low), ("max", self.high),
                                                                 ("round", self.round or math.inf))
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
        """The value of the uniform number ``u`` in [0, 1): the truncated distribution's inverse CDF at ``u``,
        rounded when asked."""
        value = self._inverse_cdf(u)
        if self.round is None:
            return value
        first, last = self.multiples()
        return float(f"{min(max(round(value / self.round), first), last) * self.round:.15g}")   # 1.255, not ...01

    def multiples(self) -> tuple[float, float]:
        """The first and last whole multiple of ``round`` in the support (as multiples: -inf, inf when open)."""
        support = self.support()
        first = math.ceil(support.low / self.round) if math.isfinite(support.low) else -math.inf
        last = math.floor(support.high / self.round) if math.isfinite(support.high) else math.inf
        if support.low_open and first * self.round == support.low:
            first += 1
        if support.high_open and last * self.round == support.high:
            last -= 1
        return first, last

    def _inverse_cdf(self, u: float) -> float:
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
    own = Distribution(kind, a, b).support()
    if not low < high or not (max(low, own.low) < min(high, own.high)):
        r.fail(f"min {low:g} and max {high:g} leave no values of {kind} [{a:g}, {b:g}] to draw")
    distribution = Distribution(kind, a, b, low, high, r.number("round", positive=True) if r.has("round") else None)
    if distribution.round is not None and distribution.multiples()[0] > distribution.multiples()[1]:
        r.fail(f"no multiple of {distribution.round:g} lies in {distribution.support()}", "round")
    return distribution
