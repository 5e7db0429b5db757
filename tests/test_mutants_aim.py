"""`make mutants` (tests/mutants.py, not part of `make test`) still finds the code it mutates: an
optimisation that rewrites a formula must re-aim its mutant, or the planted bug no longer exists."""
from __future__ import annotations

import importlib.util
import sys

import pytest
from conftest import REPO


def _mutants():
    spec = importlib.util.spec_from_file_location("mutants", REPO / "tests" / "mutants.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["mutants"] = module          # a dataclass looks its module up while the class is made
    spec.loader.exec_module(module)
    return module.MUTANTS


@pytest.mark.parametrize("mutant", _mutants(), ids=lambda m: m.name)
def test_each_mutant_s_code_occurs_exactly_once_and_its_tests_exist(mutant):
    assert (REPO / mutant.file).read_text().count(mutant.old) == 1, f"{mutant.name}: re-aim it at {mutant.file}"
    assert mutant.old != mutant.new
    assert all((REPO / path.split("::")[0]).exists() for path in mutant.tests)
