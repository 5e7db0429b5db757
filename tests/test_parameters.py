"""Parameters and start values by FMI name: checked against the modelDescription, reaching FMU and model alike."""
from __future__ import annotations

import textwrap

import numpy as np
import pytest
from conftest import SCENARIOS

from cosim.master.parameters import check_parameters
from cosim.runs.cosimulation import simulate
from cosim.runs.monolithic_run import simulate_monolithic
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides
from cosim.xy.xy_system import build_system


@pytest.mark.slow
def test_a_parameter_by_name_reaches_the_fmu_and_the_monolithic_model(fmu_dir, tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text((SCENARIOS / "paper_circle.yaml").read_text() + textwrap.dedent("""
        parameters:
          stage: {x.Kv: 2.0}
          controller_y: {k2: 3.0, "theta_start[15]": 0.5}
    """))
    scenario = with_overrides(load_scenario(path), duration=0.3, step=1e-4)
    system = build_system(scenario, fmu_dir)
    check_parameters(system)
    params = {i.name: i.parameters for i in system.instances}
    assert params["stage"]["x.Kv"] == 2.0 and params["controller_y"]["k2"] == 3.0
    assert params["controller_x"]["k2"] == 10.0                         # the others keep the scenario's
    changed = simulate(scenario, fmu_dir).results
    plain = simulate(with_overrides(load_scenario(SCENARIOS / "paper_circle.yaml"), duration=0.3, step=1e-4),
                     fmu_dir).results
    mono = simulate_monolithic(scenario).results
    columns = ["stage.x.position", "stage.y.position"]
    effect = np.max(np.abs(changed[columns].to_numpy() - plain[columns].to_numpy()))
    assert effect > 1e-2 and np.max(np.abs(changed[columns].to_numpy() - mono[columns].to_numpy())) < 5e-4
