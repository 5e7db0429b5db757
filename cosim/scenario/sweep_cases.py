"""Sweeps: a file whose ``sweep`` maps dotted key paths to lists of values is every combination of them;
one whose ``sweep`` has ``samples``, ``seed`` and ``vary`` is a Monte Carlo study (``monte_carlo.py``).

Each case is the file with its values in place, checked like any scenario, and named
``<name>[key=value,...]`` (numbered when values print alike), or ``<name>[#k]`` for the k-th sample.
"""
from __future__ import annotations

import copy
import dataclasses
import itertools
import math
from pathlib import Path
from typing import Any

from cosim.errors import ScenarioError
from cosim.scenario.monte_carlo import draw_cases, is_monte_carlo
from cosim.scenario.reader import Reader, describe
from cosim.scenario.run_names import folder_problem, name_problem
from cosim.scenario.scenario_loader import TOP_KEYS, read_scenario
from cosim.scenario.settings import Scenario
from cosim.scenario.yaml_source import locate, parse_yaml, read_text

MAX_CASES = 10_000


def load_cases(path: str | Path) -> list[Scenario]:
    """The scenario, or the cases of its ``sweep``: every combination of the listed values, or the samples drawn.

    ``sweep`` maps dotted key paths of the file (``step``, ``controller.k1``,
    ``disturbances.x.value``) to lists of values, or is ``{samples, seed, vary}``
    with a distribution per key path.  Each case is the file with its values in
    place, checked like any scenario, and named ``<name>[key=value,...]`` or ``<name>[#k]``.
    """
    path = Path(path)
    return cases_from_text(read_text(path), path)


def cases_from_text(text: str, path: Path) -> list[Scenario]:
    """``load_cases`` of the file ``path`` had it the text ``text``: relative paths in it (tables, FMUs,
    ``fmu_dir``) are taken from ``path``'s folder.  ``cosim rerun`` rebuilds a run's scenario from the text that
    its manifest recorded."""
    data, positions = parse_yaml(text, path)
    try:
        return [dataclasses.replace(case, locations=positions) for case in _cases(data, path, text)]
    except ScenarioError as exc:
        raise locate(exc, positions) from None


def _cases(data: Any, path: Path, text: str) -> list[Scenario]:
    if not (isinstance(data, dict) and "sweep" in data):
        return [read_scenario(data, path, source=text)]
    sweep = Reader(path, data["sweep"], "sweep")
    base = {k: v for k, v in data.items() if k != "sweep"}
    name = Reader(path, base).text("name", path.stem)
    problem = name_problem(name)
    if problem:
        raise ScenarioError(str(path), "name", problem)

    def check_key(key: Any) -> None:
        if not isinstance(key, str) or key.split(".")[0] not in TOP_KEYS or key.split(".")[0] in ("sweep", "name"):
            sweep.fail(f"expected a dotted key path of the scenario (such as step or controller.k1), "
                       f"found {describe(key)}")

    if is_monte_carlo(sweep.data):
        drawn = draw_cases(sweep, base, check_key, MAX_CASES)
        return [_case(base, values, f"{name}[#{k}]", f"#{k}", path, text, sample=k)
                for k, values in enumerate(drawn, start=1)]
    if not sweep.data:
        sweep.fail("expected at least one 'key.path: [values]' entry, or samples, seed and vary")
    keys, lists = [], []
    for key, values in sweep.data.items():
        check_key(key)
        if not isinstance(values, list) or not values:
            sweep.fail(f"expected a non-empty list of values, found {describe(values)}", key)
        keys.append(key)
        lists.append(values)
    count = math.prod(len(v) for v in lists)
    if count > MAX_CASES:
        sweep.fail(f"{count} cases; at most {MAX_CASES} are allowed")
    combinations = list(itertools.product(*lists))
    labels = [",".join(f"{k}={_label(v)}" for k, v in zip(keys, combination)) for combination in combinations]
    if len(set(labels)) < len(labels):                  # values that print alike: number the cases
        labels = [f"{label},#{i + 1}" for i, label in enumerate(labels)]
    return [_case(base, dict(zip(keys, combination)), f"{name}[{label}]", label, path, text)
            for combination, label in zip(combinations, labels)]


def _case(base: dict, values: dict[str, Any], name: str, label: str, path: Path, text: str,
          sample: int | None = None) -> Scenario:
    """The file ``base`` with ``values`` (key path -> value) in place, read as the case ``name``."""
    document = copy.deepcopy(base)
    for key, value in values.items():
        _put(document, key, value, str(path))
    document["name"] = name
    problem = folder_problem(name)
    if problem:
        raise ScenarioError(str(path), "sweep", problem)
    case = read_scenario(document, path, label, source=text)
    return dataclasses.replace(case, sample=sample, case_values={k: _label(v) if isinstance(v, dict) else v
                                                                  for k, v in values.items()})


def _label(value: Any) -> str:
    if isinstance(value, dict):            # a whole section swept: name it by its kind
        return str(value.get("kind", "mapping"))
    return format(value, "g") if isinstance(value, float) else str(value)


def _put(document: dict, key: str, value: Any, file: str) -> None:
    parts = key.split(".")
    node = document
    for i, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ScenarioError(file, f"sweep.{key}", f"{'.'.join(parts[:i + 1])} is not a mapping in the file")
        node = child
    node[parts[-1]] = value
