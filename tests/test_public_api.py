"""The names the README imports from ``cosim``, and the version the package metadata gives."""
from __future__ import annotations

import subprocess
import sys
from importlib.metadata import version

import pytest

import cosim


@pytest.mark.parametrize("name", sorted(cosim._EXPORTS))
def test_every_public_name_resolves_to_the_object_its_module_defines(name):
    import importlib

    assert getattr(cosim, name) is getattr(importlib.import_module(cosim._EXPORTS[name]), name)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'Nothing'"):
        cosim.Nothing  # noqa: B018


def test_importing_cosim_loads_neither_the_master_nor_the_studies():
    code = "import sys, cosim; print(sorted(m for m in sys.modules if m.startswith('cosim')))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "['cosim']"


def test_the_version_comes_from_the_package_metadata_and_the_command_line_shows_it():
    assert cosim.__version__ == version("cosim")
    done = subprocess.run([sys.executable, "-m", "cosim", "--version"], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == f"cosim {version('cosim')}"
