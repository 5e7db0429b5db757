"""FMU slave: Wang's direct adaptive fuzzy controller for one axis (eq. 4-20).

Inputs: reference position and velocity, measured position and velocity.
Output: the current command ``i_q = theta^T xi(z)``, computed from the present
inputs and ``theta`` (direct feedthrough).  Over a communication step the
inputs are held, so the adaptive law ``theta' = r e^T p_n xi(z)`` has a
constant right-hand side and ``theta`` is advanced exactly by ``h`` times it.
The 36 adaptive parameters are visible as ``theta[1]`` .. ``theta[36]``
(local, read only); they start at the parameters ``theta_start[1]`` ..
``theta_start[36]``, copied at fmi2ExitInitializationMode.  Start values are
parameters so that every host applies them (libcosim sets no local variable).
The law lives in ``afc_slave_lib.models`` (a copy of ``cosim.models``).
"""
from __future__ import annotations

import math

from afc_slave_lib import support
from afc_slave_lib.models import adaptive_fuzzy, fuzzy
from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

INPUTS = {
    "reference_position": "reference position y_m",
    "reference_velocity": "reference velocity y_m'",
    "position": "measured position x",
    "velocity": "measured velocity x'",
}
DESIGN = {
    "k1": "error polynomial s^2 + k1 s + k2 (A = [[0, 1], [-k2, -k1]])",
    "k2": "error polynomial s^2 + k1 s + k2 (A = [[0, 1], [-k2, -k1]])",
    "r": "adaptation gain",
    "q11": "Q[1,1] of A^T P + P A = -Q",
    "q12": "Q[1,2] = Q[2,1] of A^T P + P A = -Q",
    "q22": "Q[2,2] of A^T P + P A = -Q",
}

class AdaptiveFuzzyController(support.SlaveBase):
    author = "cosim project"
    description = "Direct adaptive fuzzy controller (L.X. Wang), 6x6 rules, one axis"

    output_dependencies = {"i_q": list(INPUTS)}
    #: u = theta^T xi(z): theta starts at theta_start, z is the state or the error (fuzzy_inputs)
    initial_dependencies = {"i_q": [*INPUTS, "fuzzy_inputs", *adaptive_fuzzy.THETA_START_NAMES]}
    variable_units = adaptive_fuzzy.VARIABLE_UNITS
    state_attributes = ("values", "theta_start", "theta")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = adaptive_fuzzy.AdaptiveFuzzyParameters()
        self.values: dict[str, float] = {name: 0.0 for name in INPUTS}
        self.values.update({name: float(getattr(defaults, name)) for name in DESIGN})
        self.values["fuzzy_inputs"] = defaults.fuzzy_inputs
        self.theta_start = [0.0] * fuzzy.RULE_COUNT
        self.theta = [0.0] * fuzzy.RULE_COUNT
        self.law: adaptive_fuzzy.AdaptiveFuzzyLaw | None = None
        #: the inputs ``(reference, state)`` that ``self._xi`` was computed from
        self._xi_key: tuple[tuple[float, float], tuple[float, float]] | None = None
        self._xi = [0.0] * fuzzy.RULE_COUNT
        for name, text in INPUTS.items():
            self._register_real(name, Fmi2Causality.input, None, text)
        for name, text in DESIGN.items():
            self._register_real(name, Fmi2Causality.parameter, Fmi2Variability.fixed, text)
        self.register_stored(Integer(
            "fuzzy_inputs", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
            description="fuzzy inputs z: 0 (x, x') as in section 4, 1 (e, e')"),
            setter=lambda v: self._set_design("fuzzy_inputs", int(v)))
        i_q = Real("i_q", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                   description="current command u = theta^T xi(z)", getter=self._control)
        self.register_variable(i_q)
        self._i_q_alone = [i_q.value_reference]
        for i, name in enumerate(adaptive_fuzzy.THETA_START_NAMES):
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=f"initial adaptive parameter of rule {i + 1}",
                getter=lambda i=i: self.theta_start[i], setter=lambda v, i=i: self._set_theta_start(i, v)),
                nested=False)
        for i, name in enumerate(adaptive_fuzzy.THETA_NAMES):
            self.register_variable(Real(
                name, causality=Fmi2Causality.local, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.calculated, description=f"adaptive parameter of rule {i + 1}",
                getter=lambda i=i: self.theta[i]), nested=False)

    def _register_real(self, name, causality, variability, description):
        """An input is stored plainly; a design parameter drops the law built from it."""
        self.register_stored(Real(name, causality=causality, variability=variability, description=description),
                             setter=(lambda v: self._set_design(name, float(v))) if name in DESIGN else None)

    def _set_design(self, name: str, value: float) -> None:
        self.values[name] = value
        self.law = None
        self._xi_key = None         # fuzzy_inputs may have changed what z is

    def _set_theta_start(self, i: int, value: float) -> None:
        self.theta_start[i] = float(value)
        self.theta[i] = float(value)        # i_q before initialization already uses it

    def _current_law(self) -> adaptive_fuzzy.AdaptiveFuzzyLaw:
        if self.law is None:
            params = adaptive_fuzzy.AdaptiveFuzzyParameters(
                **{name: self.values[name] for name in DESIGN}, fuzzy_inputs=int(self.values["fuzzy_inputs"]))
            self.law = adaptive_fuzzy.AdaptiveFuzzyLaw(params)
        return self.law

    def _basis(self) -> list[float]:
        """xi(z) for the present inputs, cached: the output and the step both need it."""
        v = self.values
        key = (v["reference_position"], v["reference_velocity"]), (v["position"], v["velocity"])
        if key != self._xi_key:
            self._xi = (self.law or self._current_law()).basis(*key)
            self._xi_key = key
        return self._xi

    def get_real(self, vrs):
        """i_q alone, what a master reads every step, without the generic path's plan and getter."""
        if vrs == self._i_q_alone:
            return [self._control()]
        return super().get_real(vrs)

    def _control(self) -> float:
        try:
            return adaptive_fuzzy.AdaptiveFuzzyLaw.control(self.theta, self._basis())
        except ValueError as exc:
            support.log(self, f"{self.instance_name}: cannot compute i_q: {exc}", Fmi2Status.error)
            return math.nan

    def _setup(self) -> None:
        self._current_law()
        if not all(map(math.isfinite, self.theta_start)):
            raise ValueError(f"theta_start must be finite, got {self.theta_start}")
        self.theta = list(self.theta_start)

    def _advance(self, current_time: float, step_size: float) -> None:
        xi = self._basis()          # first: it also sets self._xi_key, the inputs (reference, state)
        theta = self.theta = (self.law or self._current_law()).advanced(self.theta, *self._xi_key, xi, step_size)
        # a finite sum is all finite; only an overflowing sum of finite values needs the second look
        if not math.isfinite(sum(theta)) and not all(map(math.isfinite, theta)):
            raise FloatingPointError(f"theta became non-finite at t={current_time + step_size!r}")

    def _restored(self) -> None:
        self.law = None
        self._xi_key = None
