"""How a run is asked for: the options of ``cosim run`` that change what it computes or writes, typed.

A ``RunOptions`` travels with each case of a study (inside its ``CaseJob``),
is recorded in the run manifest (``as_manifest``, the same keys in the same
order as the command line's options) and is read back from it by ``cosim
rerun`` (``from_manifest``).  The overrides (``duration``, ``step``,
``coupling``, ``sgn_epsilon``) change the scenario as the file gives it and are
checked like the file (``applied_to``).
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.errors import CosimError
from cosim.scenario.settings import Scenario, with_overrides, with_stage_parameters
from cosim.xy.monolithic import SolverSettings

_SOLVER = SolverSettings()
#: the options that change no result (only what is logged, or which folder may be replaced): left out of a case's key
UNKEYED = ("fmi_log", "step_timeout", "overwrite", "fmu_dir")
#: the options that change which files a case writes, not its results: in a case's key only when given (such a case's
#: folder lacks files), so that a case run before the option existed keeps its key
KEYED_WHEN_GIVEN = ("no_figures", "strict_fmus")
#: the options that change the scenario file's settings, and ``fmu_dir``: the manifest's ``overrides``
OVERRIDES = ("duration", "step", "coupling", "sgn_epsilon", "fmu_dir")


#: each field's type (as its annotation reads) -> what it is, and the test of a recorded value
_KINDS = {
    "str | None": ("a text or null", lambda v: v is None or isinstance(v, str)),
    "float | None": ("a finite number or null",
                     lambda v: v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v))),
    "bool": ("true or false", lambda v: isinstance(v, bool)),
    "str": ("a text", lambda v: isinstance(v, str)),
    "float": ("a finite number", lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)),
}


@dataclass(frozen=True)
class RunOptions:
    #: the folder of the built FMUs (absolute), instead of the scenario's ``fmu_dir``
    fmu_dir: str | None = None
    duration: float | None = None
    #: the friction's sgn(v) on both axes of the built-in stage: 0 sharp, > 0 tanh(v / eps)
    sgn_epsilon: float | None = None
    #: replace an output folder that holds files that are not a cosim run
    overwrite: bool = False
    #: write no figures
    no_figures: bool = False
    #: fmu.log records every FMI call
    fmi_log: bool = False
    #: the wall-clock limit [s] of one FMI call (None: the scenario's ``step_timeout``; 0: none)
    step_timeout: float | None = None
    step: float | None = None
    coupling: str | None = None
    #: refuse an FMU whose modelDescription breaks the FMI 2.0 schema, as the scenario's ``strict_fmus: true`` does
    strict_fmus: bool = False
    #: solve the closed loop as one ODE instead of co-simulating the FMUs, with the solver below
    monolithic: bool = False
    method: str = _SOLVER.method
    rtol: float = _SOLVER.rtol
    atol: float = _SOLVER.atol

    def __post_init__(self) -> None:
        if self.fmu_dir is not None:
            object.__setattr__(self, "fmu_dir", os.path.abspath(self.fmu_dir))   # a rerun from elsewhere finds them

    @classmethod
    def from_manifest(cls, recorded: dict[str, Any]) -> RunOptions:
        """The options a manifest recorded (``as_manifest``); ``problems`` must find none."""
        problems = cls.problems(recorded)
        if problems:
            raise CosimError("the recorded options: " + "; ".join(problems))
        return cls(**recorded)

    @classmethod
    def problems(cls, recorded: dict[str, Any]) -> list[str]:
        """What keeps ``recorded`` from being options of this cosim's runs, one line each: an unknown key, or a value
        of another type."""
        fields = {f.name: f for f in dataclasses.fields(cls)}
        found = [f"{key}: not an option of this cosim's runs" for key in recorded if key not in fields]
        for name, value in recorded.items():
            kind = _KINDS.get(fields[name].type) if name in fields else None
            if kind is not None and not kind[1](value):
                found.append(f"{name}: expected {kind[0]}, found {value!r:.60}")
        return found

    def as_manifest(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def keyed(self) -> dict[str, Any]:
        """What a case's key holds of the options: those that change its results (``UNKEYED`` left out), and
        ``KEYED_WHEN_GIVEN`` only where given."""
        return {k: v for k, v in self.as_manifest().items()
                if k not in UNKEYED and (v or k not in KEYED_WHEN_GIVEN)}

    def overrides(self) -> dict[str, Any]:
        """The overrides given, in ``OVERRIDES``' order (the manifest's)."""
        values = self.as_manifest()
        return {k: values[k] for k in OVERRIDES if values[k] is not None}

    @property
    def solver(self) -> SolverSettings:
        return SolverSettings(self.method, self.rtol, self.atol)

    @property
    def fmu_folder(self) -> Path | None:
        return Path(self.fmu_dir) if self.fmu_dir else None

    def applied_to(self, scenario: Scenario) -> Scenario:
        """``scenario`` with the overrides applied, each checked as the file's own settings are."""
        scenario = with_overrides(scenario, step=self.step, coupling=self.coupling, duration=self.duration,
                                  strict_fmus=True if self.strict_fmus else None)
        if self.sgn_epsilon is not None:
            if scenario.own_system is not None:
                raise CosimError(f"{scenario.path}: --sgn-epsilon sets the built-in stage's friction; this scenario "
                                 f"has a system of its own: set x.sgn_epsilon among its instance's parameters")
            scenario = with_stage_parameters(scenario, {f"{a}.sgn_epsilon": self.sgn_epsilon for a in ("x", "y")})
        return scenario
