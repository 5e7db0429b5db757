"""``cosim simulate FMU``: one FMU run without a scenario file, as FMPy's ``fmpy simulate`` runs it.

The options become a scenario (``scenario/fmu_scenario.py``), which runs as ``cosim run`` runs a file: the same
files, supervision and exit codes.  The scenario is written into the results folder (``scenario.yaml``), where
``cosim rerun`` finds it and from where the next run may start.
"""
from __future__ import annotations

from pathlib import Path

from cosim.processes.stop_signals import StopSignals
from cosim.runs.run_options import RunOptions
from cosim.scenario.fmu_scenario import FmuRequest, scenario_for, scenario_text
from cosim.studies.study_runner import StudyOptions, default_folder, run_into

#: the generated scenario's name in the results folder
SCENARIO_FILE = "scenario.yaml"


def simulate_fmu_file(request: FmuRequest, options: RunOptions, study: StudyOptions, out: str | None,
                      print_scenario: bool, stops: StopSignals) -> int:
    """Run ``request`` into ``out`` (default ``results/<the FMU's name>``), or print its scenario; the exit code."""
    from cosim.master.fmi.description_checks import fmu_warnings
    from cosim.runs.run_folder import check_target, real_target
    from cosim.scenario.sweep_cases import cases_from_text

    scenario = scenario_for(request)
    fmu_warnings({"": request.fmu}, options.strict_fmus)          # strict: refused here, naming the FMU
    text = scenario_text(scenario)
    if print_scenario:
        print(text, end="")
        return 0
    target = Path(out) if out else default_folder(scenario["name"])
    check_target(target, options.overwrite)
    path = real_target(target) / SCENARIO_FILE                     # where it is kept, as the manifest names it
    (case,) = cases_from_text(text, path)
    return run_into([options.applied_to(case)], options, study, target, True, str(path), stops,
                    texts={SCENARIO_FILE: text})[1]
