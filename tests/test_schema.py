"""`cosim schema`: a JSON Schema that every shipped scenario meets and that refuses what is malformed."""
from __future__ import annotations

import json

import jsonschema
import pytest
import warm_command
import yaml
from conftest import REPO, SCENARIOS

from cosim.scenario import scenario_loader, signal_readers
from cosim.scenario.schema import scenario_schema
from cosim.scenario.yaml_source import _UniqueKeyLoader

SCHEMA = scenario_schema()
VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)


def _document(path):
    return yaml.load(path.read_text(), Loader=_UniqueKeyLoader)


def test_the_schema_is_valid_and_printed_by_the_command_line():
    jsonschema.Draft202012Validator.check_schema(SCHEMA)
    done = warm_command.run(["schema"], timeout=60)
    assert done.returncode == 0 and json.loads(done.stdout) == SCHEMA


def test_the_schema_has_exactly_the_loaders_keys_and_signal_kinds():
    assert set(SCHEMA["properties"]) == set(scenario_loader.TOP_KEYS) | {"sweep"}
    kinds = [variant["properties"]["kind"]["const"] for variant in SCHEMA["$defs"]["signal"]["oneOf"]]
    assert kinds == list(signal_readers.SIGNAL_KINDS)


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_meets_the_schema(path):
    VALIDATOR.validate(_document(path))


@pytest.mark.parametrize("name", ["15_unknown_top_key", "16_unknown_stage_key", "17_unknown_signal_kind",
                                  "08_step_is_text", "06_missing_duration", "21_boolean_as_number",
                                  "45_points_not_pairs", "59_connection_syntax", "54_parameter_not_a_scalar",
                                  "68_limits_unknown_key", "69_limits_not_positive", "70_limits_bytes_not_whole",
                                  "71_limits_not_a_number", "94_monte_carlo_two_distributions",
                                  "98_monte_carlo_with_a_grid"])
def test_malformed_files_fail_the_schema_too(name):
    document = _document(REPO / "tests" / "bad_scenarios" / f"{name}.yaml")
    assert not VALIDATOR.is_valid(document)


def test_a_limits_section_meets_the_schema():
    document = _document(SCENARIOS / "paper.yaml")
    document["limits"] = {"internal_steps": 2e7, "noise_samples": 1e8, "breakpoints": 5e6,
                          "fmu_unpacked_bytes": 1073741824}
    VALIDATOR.validate(document)
