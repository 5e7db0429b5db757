"""Every bad scenario in tests/bad_scenarios/ is refused with its message, exit code 2, no traceback, no files.

Each file's first line is ``# expect: <text>``: a part of the one-line message the
command line must print.  The files run through ``cosim run`` and ``cosim check`` (in this
process: ``cli.main``, the function the ``cosim`` command calls).
"""
from __future__ import annotations

import string

import pytest
import yaml
from conftest import REPO, SCENARIOS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim import cli
from cosim.errors import ScenarioError
from cosim.scenario.scenario_loader import load_scenario

BAD = sorted((REPO / "tests" / "bad_scenarios").glob("*.yaml"))


def _expected(path) -> str:
    first = path.read_bytes().split(b"\n", 1)[0].decode("utf-8")
    assert first.startswith("# expect: "), path
    return first[len("# expect: "):]


def test_the_corpus_is_large_enough():
    assert len(BAD) >= 30


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
def test_a_bad_scenario_is_refused_with_its_message(path, fmu_dir, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["run", str(path), "--out", str(out), "--duration", "0.01"]
    if "fmu_dir" not in path.read_text(errors="replace"):
        args += ["--fmu-dir", str(fmu_dir)]
    code = cli.main(args)
    err = capsys.readouterr().err
    assert code == 2, err
    assert _expected(path) in err, err
    assert err.startswith("error: ") and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
def test_cosim_check_refuses_a_bad_scenario_with_its_message_too(path, fmu_dir, capsys):
    args = ["check", str(path), "--duration", "0.01"]
    if "fmu_dir" not in path.read_text(errors="replace"):
        args += ["--fmu-dir", str(fmu_dir)]
    code = cli.main(args)
    captured = capsys.readouterr()
    assert code == 2, captured
    assert _expected(path) in captured.err and captured.err.startswith("error: ") and "Traceback" not in captured.err
    assert captured.out == ""                   # nothing called valid


VALID = (SCENARIOS / "paper.yaml").read_text()


def _loads_or_refuses(path) -> None:
    """The loader's whole contract: a scenario, or its own error; anything else fails the test."""
    try:
        load_scenario(path)
    except ScenarioError:
        pass
scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=20))
documents = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(string.ascii_letters + "._", max_size=12), inner, max_size=5)),
    max_leaves=20)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(document=documents)
def test_any_yaml_document_gives_a_scenario_or_a_scenario_error(document, tmp_path):
    path = tmp_path / "any.yaml"
    path.write_text(yaml.safe_dump(document))
    _loads_or_refuses(path)


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_a_valid_scenario_with_one_value_changed_gives_a_scenario_or_a_scenario_error(data, tmp_path):
    document = yaml.safe_load(VALID)
    node = document
    while True:                                # walk to a random leaf and replace it
        key = data.draw(st.sampled_from(sorted(node, key=str)))
        if isinstance(node[key], dict) and data.draw(st.booleans()):
            node = node[key]
            continue
        node[key] = data.draw(documents)
        break
    path = tmp_path / "mutated.yaml"
    path.write_text(yaml.safe_dump(document))
    _loads_or_refuses(path)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=200))
def test_any_text_gives_a_scenario_or_a_scenario_error(text, tmp_path):
    path = tmp_path / "text.yaml"
    path.write_text(text, encoding="utf-8")
    _loads_or_refuses(path)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(["step", "duration", "controller.k1", "stage.x.Fc", "disturbances.x", "coupling",
                            "name", "sweep", "references.x.kind", "nonsense.key"]),
       values=st.one_of(st.lists(documents, max_size=3), documents))
def test_any_sweep_gives_cases_or_a_scenario_error(key, values, tmp_path):
    from cosim.scenario.sweep_cases import load_cases

    path = tmp_path / "sweep.yaml"
    path.write_text(VALID + "\n" + yaml.safe_dump({"sweep": {key: values}}))
    try:
        load_cases(path)
    except ScenarioError:
        pass
