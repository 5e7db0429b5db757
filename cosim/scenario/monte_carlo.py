"""A Monte Carlo sweep: ``sweep: {samples: 200, seed: 1, vary: {stage.x.J: {uniform: [2.5e-3, 3.3e-3]}}}``.

Every case's values are drawn here, in the process that reads the file, before any case runs: case k (from
1) draws from child k - 1 of ``numpy.random.SeedSequence(seed)`` (``spawn``), one uniform number per varied
key in the file's order, each mapped through its distribution's inverse CDF (``distributions.py``).  So case
k's values depend on the seed, the distributions and k only: not on the number of samples, nor on how many
workers run the cases.  A distribution that can draw outside its key's valid range is refused.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from cosim.scenario.distributions import read_distribution
from cosim.scenario.reader import Reader, describe
from cosim.scenario.value_ranges import valid_range

MONTE_CARLO_KEYS = ("samples", "seed", "vary")


def is_monte_carlo(sweep: Any) -> bool:
    """Whether a ``sweep`` mapping draws samples (rather than listing a grid of values)."""
    return isinstance(sweep, dict) and any(key in sweep for key in MONTE_CARLO_KEYS)


def draw_cases(sweep: Reader, document: dict, check_key: Callable[[Any], None],
               max_cases: int) -> list[dict[str, float]]:
    """Each case's drawn values (key path -> value), for the sweep ``sweep`` of the file ``document`` (without
    its sweep); ``check_key`` refuses what is not a key path of the scenario."""
    sweep.check_keys(MONTE_CARLO_KEYS)
    samples = _whole(sweep, "samples", None)
    if not 1 <= samples <= max_cases:
        sweep.fail(f"expected a whole number from 1 to {max_cases}, found {samples}", "samples")
    seed = _whole(sweep, "seed", 0)
    vary = sweep.child("vary")
    if not vary.data:
        vary.fail("expected at least one 'key.path: {distribution}' entry (uniform, normal or lognormal)")
    distributions = {}
    for key in vary.data:
        check_key(key)
        distribution = read_distribution(vary.child(key))
        valid = valid_range(document, key)
        if not valid.includes(distribution.support()):
            vary.fail(f"{key} must be {valid}, but {distribution} can draw values outside that range; "
                      f"truncate it with min or max inside the range", key)
        distributions[key] = distribution
    cases = []
    for child in np.random.SeedSequence(seed).spawn(samples):
        uniforms = np.random.default_rng(child).random(len(distributions))
        cases.append({key: d.draw(float(u)) for (key, d), u in zip(distributions.items(), uniforms)})
    return cases


def _whole(r: Reader, name: str, default: int | None) -> int:
    value = r.data.get(name, default)
    if value is None:
        r.fail("required key is missing (expected a whole number)", name)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        r.fail(f"expected a whole number >= 0, found {describe(value)}", name)
    return value
