"""Shared fixtures: the FMUs are built once per test session from the current sources."""
from __future__ import annotations

from pathlib import Path

import pytest

from cosim.fmu_build import FMU_SOURCES, build_fmu, fmu_path
from cosim.master.fmi import pythonfmu_exit

# The tests load FMUs through fmpy.simulate_fmu too: protect this process's exit as cosim does its own.
pythonfmu_exit.install()

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fmus")
    for source in FMU_SOURCES:
        build_fmu(source, out)
    return out


@pytest.fixture(scope="session")
def stage_fmu(fmu_dir) -> Path:
    return fmu_path("XYStage", fmu_dir)


@pytest.fixture(scope="session")
def controller_fmu(fmu_dir) -> Path:
    return fmu_path("AdaptiveFuzzyController", fmu_dir)
